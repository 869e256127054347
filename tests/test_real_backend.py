"""The real backend on loopback (DESIGN §6, issue #14 items 1-4, 7): the seam, protocol v1, server safety
and watchdog, token, the sim server with its cameras and expert, `envs.make(backend="real")`."""

import ast
import threading
import time
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

import envs
from envs.interfaces import RobotState
from envs.real.client import RobotClient, RobotError
from envs.real.protocol import ProtocolError, parse_pose, state_from_json, state_to_json
from envs.real.safety import SafetyError, SafetyLimits
from envs.real.server import ArmDriver, RobotServer, ServerThread, check_bind
from envs.real.sim_server import build_server

ROOT = Path(__file__).resolve().parents[1]
DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
LIMITS = SafetyLimits((0.2, -0.35, 0.025), (0.8, 0.45, 0.4), max_step=0.03, max_rotation_step=0.2)


class FakeArm(ArmDriver):
    """An arm that goes where it is told (no sim): what a driver for a new arm looks like, minimally."""

    name, task = "fake", "tennis_ball_pnp_v0"

    def __init__(self):
        self.pos, self.mat, self.closed = np.array([0.45, 0.0, 0.2]), DOWN.copy(), False
        self.holds, self.fail_next = 0, False

    def state(self) -> RobotState:
        return RobotState(self.pos.copy(), self.mat.copy(), np.zeros(6), 0.0 if self.closed else 1.0, 0.0, self.closed)

    def move(self, pos, mat):
        if self.fail_next:
            raise RuntimeError("joint 3 over its torque limit")
        self.pos, self.mat = np.array(pos), np.array(mat)

    def gripper(self, closed):
        self.closed = closed

    def reset(self, pos, mat, scene_seed):
        self.pos, self.mat, self.closed, self.fail_next = np.array(pos), np.array(mat), False, False

    def hold(self):
        self.holds += 1


@pytest.fixture
def fake_server():
    arm = FakeArm()
    with ServerThread(RobotServer(arm, LIMITS)) as thread:
        yield arm, thread, RobotClient(thread.url)


@pytest.fixture(scope="module")
def sim_server():
    with ServerThread(build_server("tennis_ball_pnp_v0")) as thread:
        yield thread


def post_pose(client, pos, mat=DOWN):
    return client.request("POST", "/pose", {"pos": list(pos), "mat": np.asarray(mat).reshape(-1).tolist()})


# ---------------------------------------------------------------- the seam
def test_the_env_layer_imports_neither_mujoco_nor_an_http_library():
    for path in ("envs/pettingzoo_env.py", "envs/interfaces.py"):
        tree = ast.parse((ROOT / path).read_text())
        names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert not names & {"mujoco", "dm_control", "httpx", "requests", "urllib", "http", "starlette", "uvicorn"}
        assert "envs.sim.robot" not in (ROOT / path).read_text()


# ---------------------------------------------------------------- protocol
def test_state_round_trips_and_malformed_poses_are_named():
    s = RobotState(np.array([0.1, 0.2, 0.3]), DOWN, np.arange(6.0), 0.5, 0.25, True, 12.5)
    back = state_from_json(state_to_json(s))
    np.testing.assert_allclose(back.tcp_mat, DOWN)
    assert (back.gripper_opening, back.gripper_force, back.gripper_closed, back.stamp) == (0.5, 0.25, True, 12.5)
    with pytest.raises(ProtocolError, match="missing field 'mat'"):
        parse_pose({"pos": [0, 0, 0]})
    with pytest.raises(ProtocolError, match="'pos' must be 3 numbers"):
        parse_pose({"pos": [0, 0], "mat": list(DOWN.reshape(-1))})
    with pytest.raises(ProtocolError, match="NaN or inf"):
        parse_pose({"pos": [0, float("nan"), 0], "mat": list(DOWN.reshape(-1))})
    with pytest.raises(ProtocolError, match="protocol 2"):
        state_from_json({**state_to_json(s), "protocol": 2})


# ---------------------------------------------------------------- server safety
def test_server_limits_every_pose_to_one_step_inside_the_workspace(fake_server):
    arm, _, client = fake_server
    d = post_pose(client, [0.60, 0.0, 0.2])  # 15 cm away: one step of 3 cm
    assert d["clipped"] and np.allclose(d["tcp_pos"], [0.48, 0.0, 0.2])
    for _ in range(10):
        d = post_pose(client, [0.48, 0.0, -0.5])  # under the table: stops at the box
    assert np.isclose(d["tcp_pos"][2], 0.025)
    tilted = DOWN @ np.array([[1, 0, 0], [0, np.cos(1.0), -np.sin(1.0)], [0, np.sin(1.0), np.cos(1.0)]])
    d = post_pose(client, arm.pos, tilted)  # 1 rad at once: turned 0.2 rad
    angle = np.arccos((np.trace(np.asarray(d["tcp_mat"]).reshape(3, 3) @ DOWN.T) - 1) / 2)
    assert d["clipped"] and angle == pytest.approx(0.2, abs=1e-6)
    with pytest.raises(RobotError, match="HTTP 400.*not a rotation matrix"):
        post_pose(client, arm.pos, 2 * DOWN)
    with pytest.raises(RobotError, match="HTTP 400.*'pos' must be 3 numbers"):
        client.request("POST", "/pose", {"pos": [1, 2], "mat": list(DOWN.reshape(-1))})
    with pytest.raises(RobotError, match="HTTP 400.*'closed' must be true or false"):
        client.request("POST", "/gripper", {"closed": "yes"})
    with pytest.raises(RobotError, match="outside the workspace box"):
        client.request("POST", "/reset", {"pos": [2.0, 0, 0.2], "mat": list(DOWN.reshape(-1))})


def test_watchdog_holds_the_pose_300_ms_after_the_last_command(fake_server):
    arm, _, client = fake_server
    post_pose(client, arm.pos)
    assert not client.request("GET", "/state")["held"]
    time.sleep(0.6)
    assert client.request("GET", "/state")["held"] and arm.holds == 1
    reaction = client.health()["watchdog_reaction_s"]
    assert len(reaction) == 1 and 0.3 <= reaction[0] < 0.45
    assert not post_pose(client, arm.pos)["held"]  # the next command moves again


def test_a_driver_error_stops_the_robot_until_reset(fake_server):
    arm, _, client = fake_server
    arm.fail_next = True
    with pytest.raises(RobotError, match="HTTP 500.*joint 3 over its torque limit"):
        post_pose(client, arm.pos)
    assert arm.holds >= 1 and client.health()["status"] == "error"
    with pytest.raises(RobotError, match="HTTP 409.*stopped after an error .*torque limit.*POST /reset"):
        post_pose(client, arm.pos)
    client.request("POST", "/reset", {"pos": [0.45, 0, 0.2], "mat": list(DOWN.reshape(-1))})
    assert client.health()["status"] == "ok"
    client.request("POST", "/stop")
    with pytest.raises(RobotError, match="HTTP 409.*stopped: POST /reset"):
        client.request("POST", "/gripper", {"closed": True})


def test_binding_beyond_loopback_needs_a_token_and_requests_need_it():
    check_bind("127.0.0.1", None)
    check_bind("::1", None)
    with pytest.raises(ValueError, match="refusing to bind '0.0.0.0' without a token"):
        check_bind("0.0.0.0", None)
    with pytest.raises(ValueError, match="without a token"):
        ServerThread(RobotServer(FakeArm(), LIMITS), host="0.0.0.0")
    with ServerThread(RobotServer(FakeArm(), LIMITS, token="s3cret")) as thread:
        for headers in ({}, {"Authorization": "Bearer wrong"}):
            r = httpx.get(thread.url + "/state", headers=headers)
            assert r.status_code == 401 and "token" in r.json()["error"]
        with pytest.raises(RobotError, match="HTTP 401"):
            RobotClient(thread.url, token="").health()
        assert RobotClient(thread.url, token="s3cret").health()["status"] == "ok"


# ---------------------------------------------------------------- the sim server
def test_the_expert_succeeds_through_the_sim_server_as_in_the_sim(sim_server):
    def success_rate(env, episodes=10):
        expert, wins = envs.make_expert(env), 0
        for ep in range(episodes):
            env.reset(seed=ep)
            expert.reset()
            info = {}
            while env.agents:
                _, _, _, _, infos = env.step(expert.act())
                info = infos["arm"]
            wins += info["is_success"]
        return wins / episodes

    real = envs.make("tennis_ball_pnp_v0", backend="real", robot_url=sim_server.url, obs_mode="state")
    sim = envs.make("tennis_ball_pnp_v0", obs_mode="state")
    assert real.observation_space("arm") == sim.observation_space("arm")
    assert real.state().shape == sim.state().shape
    through_server = success_rate(real)
    assert through_server >= 0.95 and through_server >= success_rate(sim) - 0.1
    real.close()
    sim.close()


def test_pixels_over_the_sim_servers_camera_streams(sim_server):
    env = envs.make(
        "tennis_ball_pnp_v0",
        backend="real",
        robot_url=sim_server.url,
        obs_mode="pixels",
        image_size=48,
        cameras="server",
    )
    obs, _ = env.reset(seed=3)
    first = obs["arm"]["side"].copy()
    assert first.shape == (48, 48, 3) and first.dtype == np.uint8 and first.std() > 5
    for _ in range(8):
        obs, *_ = env.step({"arm": np.array([0, 0, -1, 0, 0, 0], np.float32), "gripper": np.int64(1)})
        time.sleep(0.06)  # frames arrive at 20 fps, asynchronously, as from a real camera
    assert np.abs(obs["arm"]["wrist"].astype(int) - obs["gripper"]["wrist"]).max() == 0
    assert np.abs(obs["arm"]["side"].astype(int) - first).mean() > 0.5  # the arm moved in the picture
    r = httpx.get(sim_server.url + "/camera/side")
    frame = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR)
    assert frame.shape == (64, 64, 3) and float(r.headers["x-frame-time"]) > time.time() - 5
    assert httpx.get(sim_server.url + "/camera/nope").status_code == 404
    env.close()


def test_real_backend_errors_are_clear(fake_server):
    _, thread, _ = fake_server
    with pytest.raises(ValueError, match="needs robot_url"):
        envs.make("tennis_ball_pnp_v0", backend="real")
    with pytest.raises(ValueError, match="options of backend='real'"):
        envs.make("tennis_ball_pnp_v0", robot_url="http://127.0.0.1:1")
    with pytest.raises(RobotError, match="cannot reach the robot server"):
        envs.make("tennis_ball_pnp_v0", backend="real", robot_url="http://127.0.0.1:9")
    with pytest.raises(RuntimeError, match="no object poses.*obs_mode='pixels'"):
        envs.make("tennis_ball_pnp_v0", backend="real", robot_url=thread.url, obs_mode="state")
    with pytest.raises(ValueError, match="no camera for observation key 'wrist'"):
        envs.make("tennis_ball_pnp_v0", backend="real", robot_url=thread.url, obs_mode="pixels")


def test_concurrent_clients_are_serialized_by_the_server(fake_server):
    arm, thread, _ = fake_server
    errors = []

    def hammer():
        c = RobotClient(thread.url)
        try:
            for _ in range(20):
                post_pose(c, [0.45, 0.0, 0.2])
        except Exception as err:  # noqa: BLE001
            errors.append(err)

    threads = [threading.Thread(target=hammer) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and RobotClient(thread.url).health()["counts"]["pose"] == 80


def test_safety_limits_refuse_a_non_rotation():
    with pytest.raises(SafetyError, match="not a rotation matrix"):
        LIMITS.limit_pose(np.zeros(3) + 0.3, DOWN, np.zeros(3) + 0.3, np.eye(3) * 2)


def test_the_client_refuses_a_server_of_another_task_or_layout(sim_server, monkeypatch):
    """A server started for tennis must not record 'banana' demos: the task and the layout are checked at
    connect, with one line naming both."""
    with pytest.raises(RobotError, match="serves 'tennis_ball_pnp_v0', not 'banana_pnp_v0'"):
        envs.make("banana_pnp_v0", backend="real", robot_url=sim_server.url, obs_mode="pixels", cameras="server")
    health = RobotClient(sim_server.url).health()
    assert health["task"] == "tennis_ball_pnp_v0" and health["layout"]["state"][0] == "tcp_pos:3"
    import envs.real.client as client_module

    monkeypatch.setattr(client_module, "LAYOUT", {**client_module.LAYOUT, "gripper": ["width:1"]})
    with pytest.raises(RobotError, match="declares the layout"):
        envs.make("tennis_ball_pnp_v0", backend="real", robot_url=sim_server.url, obs_mode="pixels", cameras="server")


def test_a_driver_must_declare_its_task_and_unknown_routes_answer_json(fake_server):
    class Anonymous(FakeArm):
        task = ""

    with pytest.raises(ValueError, match="declares no task"):
        RobotServer(Anonymous(), LIMITS)
    _, thread, _ = fake_server
    import httpx

    for method, path in (("GET", "/nowhere"), ("POST", "/health")):
        r = httpx.request(method, thread.url + path)
        assert r.status_code in (404, 405) and r.json()["protocol"] == 1 and path in r.json()["error"]
