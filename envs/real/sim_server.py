"""Serve a MuJoCo task over the robot server protocol (docs/design.md §6), so the real path runs on loopback.

    python -m envs.real.sim_server --env tennis_ball_pnp_v0                 # http://127.0.0.1:8765
    python -m envs.real.sim_server --env tennis_ball_pnp_v0 --realtime      # clients pace at 10 Hz, as for an arm
    python -m envs.real.sim_server --env ID --host 0.0.0.0 --token SECRET   # another address needs a token

`SimDriver` is the `ArmDriver` of the sim (and the reference for writing one for a real arm): /pose steps
the physics one control period at once (with `--realtime` the server says it moves in real time, so
clients pace their commands at the control rate and measure the state after each period), /reset sets the scene up from
the client's `scene_seed`, the state carries the sim's ground truth in `sim`, and `/sim/expert` answers
with the scripted expert's action. Its cameras render the task's cameras on their own threads.
"""

from __future__ import annotations

import argparse
import os
import signal
import threading

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from starlette.requests import Request  # noqa: E402
from starlette.responses import JSONResponse  # noqa: E402
from starlette.routing import Route  # noqa: E402

import envs  # noqa: E402
from envs.interfaces import RobotState  # noqa: E402
from envs.real.protocol import VERSION  # noqa: E402
from envs.real.server import ArmDriver, CameraSource, RobotServer, ServerThread  # noqa: E402
from envs.real.world import limits_for  # noqa: E402
from envs.sim.rendering import CameraRenderer  # noqa: E402


class SimDriver(ArmDriver):
    """The sim env's robot behind the protocol; ground truth in `extras()`."""

    sim = True

    def __init__(self, env_id: str, realtime: bool = False):
        self.env = envs.make(env_id, obs_mode="state")
        self.world, self.robot = self.env.world, self.env.robot
        self.name, self.task, self.realtime = f"sim:{env_id}", env_id, bool(realtime)
        self.control_hz = float(self.robot.control_hz)
        self.expert = envs.make_expert(self.env)
        self.world.begin_episode(np.random.default_rng(0))
        self.robot.reset(self.env.home_pos, self.env.home_mat)

    def state(self) -> RobotState:
        return self.robot.state()

    def move(self, pos: np.ndarray, mat: np.ndarray) -> None:
        self.robot.command_pose(pos, mat)  # the period's physics at once; with --realtime the client paces

    def gripper(self, closed: bool) -> None:
        self.env.gripper_closed = bool(closed)  # the expert reads the commanded state here
        self.robot.command_gripper(closed)

    def reset(self, pos: np.ndarray, mat: np.ndarray, scene_seed: int | None) -> None:
        if scene_seed is not None:
            self.world.begin_episode(np.random.default_rng(scene_seed))
        self.robot.reset(pos, mat)
        self.env.gripper_closed = False
        self.expert.reset()

    def hold(self) -> None:
        self.robot.stop()

    def extras(self) -> dict:
        w = self.world
        return {
            "sim": {
                "success": w.success(),
                "potential": w.potential(),
                "progress": w.progress(),
                "stage": w.stage(),
                "object_in_workspace": w.object_in_workspace(),
                "over_goal": w.over_goal(),
                "objects": [
                    {"pos": p.tolist(), "mat": m.reshape(-1).tolist(), "vel": v.tolist()}
                    for (p, m), v in zip(w.objects(), w.object_velocities(), strict=True)
                ],
                "target_pos": np.asarray(w.target_pos(), float).tolist(),
            }
        }

    def camera_names(self) -> dict[str, str]:
        """Observation key -> model camera (the scene cameras and the wrist)."""
        cams = {cam.split("/")[-1]: cam for cam in self.env.task.config.scene_cameras}
        return {**cams, "wrist": self.robot.wrist_camera}

    def close(self) -> None:
        self.env.close()


def sim_cameras(driver: SimDriver, server_lock: threading.RLock, size: int, fps: float) -> dict[str, CameraSource]:
    """One streaming camera per task camera; each renders on its own thread with its own GL context."""
    sources = {}
    for key, cam in driver.camera_names().items():
        state = {"renderer": None}

        def grab(cam=cam, state=state) -> np.ndarray:
            if state["renderer"] is None:  # made in the camera's thread: a GL context belongs to one thread
                state["renderer"] = CameraRenderer(driver.robot.model, size, size)
            with server_lock:
                return state["renderer"].render(driver.robot.data, cam)

        def release(state=state) -> None:
            if state["renderer"] is not None:
                state["renderer"].close()
                state["renderer"] = None

        sources[key] = CameraSource(key, grab, fps=fps, release=release)
    return sources


def build_server(
    env_id: str,
    token: str | None = None,
    realtime: bool = False,
    camera_size: int = 64,
    camera_fps: float = 30.0,
    watchdog_timeout: float = 0.3,
) -> RobotServer:
    driver = SimDriver(env_id, realtime=realtime)
    lock = threading.RLock()

    def expert_action(request: Request) -> JSONResponse:
        with lock:
            a = driver.expert.act()
        return JSONResponse({"protocol": VERSION, "arm": np.asarray(a["arm"]).tolist(), "gripper": int(a["gripper"])})

    def expert_reset(request: Request) -> JSONResponse:
        with lock:
            driver.expert.reset()
        return JSONResponse({"protocol": VERSION})

    routes = [
        Route("/sim/expert", expert_action, methods=["GET"]),
        Route("/sim/expert/reset", expert_reset, methods=["POST"]),
    ]
    return RobotServer(
        driver,
        limits_for(driver.env.task),
        cameras=sim_cameras(driver, lock, camera_size, camera_fps),
        token=token,
        watchdog_timeout=watchdog_timeout,
        extra_routes=routes,
        lock=lock,  # one lock for commands, ground truth, the expert and the cameras
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m envs.real.sim_server",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--env", required=True, choices=envs.ENV_IDS, help="the task to serve")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (not loopback: needs --token)")
    p.add_argument("--port", type=int, default=8765, help="TCP port of the robot server")
    p.add_argument("--token", default=None, help="required in every request (default: $HARC_ROBOT_TOKEN, never shown)")
    p.add_argument("--realtime", action="store_true", help="tell clients to pace at the control rate, as for an arm")
    p.add_argument("--camera-size", type=int, default=64, help="px of the served camera frames")
    p.add_argument("--camera-fps", type=float, default=30.0, help="frames per second of each camera thread")
    args = p.parse_args(argv)
    if args.token is None:
        args.token = os.environ.get("HARC_ROBOT_TOKEN", "")
    server = build_server(args.env, args.token or None, args.realtime, args.camera_size, args.camera_fps)
    try:
        thread = ServerThread(server, args.host, args.port)
    except ValueError as err:
        server.close()
        p.error(str(err))
    thread.start()
    print(f"serving {args.env} on {thread.url} (protocol v{VERSION}); Ctrl-C stops", flush=True)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        done.wait()
    except KeyboardInterrupt:
        pass
    thread.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
