"""The robot parts of the task set (DESIGN §2.1): arms' kinematics and the grippers' grasping behaviour."""

import mujoco
import numpy as np
import pytest

import envs
from envs.pettingzoo_env import HOME_MAT
from envs.sim import arms, grippers
from envs.sim.arena import CameraSpec, build_arena
from envs.sim.robot import SimRobot
from tests.conftest import SMALL


def _robot(arm, gripper, prop=None, prop_pos=(0.5, 0.0, 0.3)):
    arena = build_arena([CameraSpec("render", (1.4, 0.9, 0.8), (0.4, 0.0, 0.1))])
    arm.model.find("site", arm.flange_site).attach(gripper.model)
    arena.worldbody.add("site", name="robot_base", pos=(0, 0, 0)).attach(arm.model)
    if prop is not None:
        arena.worldbody.add("site", name="prop_site", pos=prop_pos).attach(prop).add("freejoint")
    return SimRobot(arena, arm, gripper)


def test_panda_like_zero_configuration_matches_published_kinematics():
    robot = _robot(arms.panda_like(), grippers.compliant_gripper())
    robot.set_arm_configuration(np.zeros(7))
    flange = mujoco.mj_name2id(robot.model, mujoco.mjtObj.mjOBJ_SITE, "arm/flange")
    # Panda at q = 0: flange at x = a7, z = d1 + d3 + d5 - d_flange (modified DH)
    np.testing.assert_allclose(robot.data.site_xpos[flange], [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107], atol=1e-9)
    assert len(robot.arm_dofs) == 7
    lo, hi = robot.model.jnt_range[robot.model.dof_jntid[robot.arm_dofs]].T
    np.testing.assert_allclose(lo[[1, 3, 5]], [-1.7628, -3.0718, -0.0175])
    np.testing.assert_allclose(hi[[1, 3, 5]], [1.7628, -0.0698, 3.7525])


def test_humanoid_has_one_active_seven_dof_arm_and_a_head_camera():
    spec = arms.humanoid_upper_body()
    robot = _robot(spec, grippers.parallel_gripper())
    m = robot.model
    assert len(spec.joints) == 7 and len(robot.arm_dofs) == 7
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)}
    body_joints = {n for n in names if n.startswith("arm/") and not n.startswith("arm/gripper/")}
    assert body_joints == {f"arm/{j}" for j in spec.joints}  # the other arm, torso and head are held still
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "arm/head") >= 0


@pytest.mark.parametrize("make_arm", [arms.ur5e_like, arms.panda_like, arms.humanoid_upper_body])
def test_controller_tracks_a_pose_with_every_arm(make_arm):
    robot = _robot(make_arm(), grippers.parallel_gripper())
    start = np.array([0.3, -0.17, 0.12]) if make_arm is arms.humanoid_upper_body else np.array([0.45, 0.0, 0.25])
    robot.set_arm_configuration(robot.solve_ik(start, HOME_MAT, robot.arm.home_qpos))
    goal = start + np.array([0.04, 0.03, -0.03])
    for _ in range(15):
        robot.step(goal, HOME_MAT)
    assert np.linalg.norm(robot.tcp_pos - goal) < 0.003


def _close_on(radius: float, depth: float):
    """Close the compliant gripper on a ball held at `depth` below the palm's hinges; which segments touch?"""
    ball = mjcf_ball(radius)
    robot = _robot(arms.ur5e_like(), grippers.compliant_gripper(), ball)
    tcp = np.array([0.5, 0.0, 0.3])
    robot.set_arm_configuration(robot.solve_ik(tcp, HOME_MAT, robot.arm.home_qpos))
    qpos = robot.model.jnt_qposadr[robot.model.body_jntadr[robot.model.nbody - 1]]
    robot.data.qpos[qpos : qpos + 3] = robot.tcp_pos + np.array([0, 0, 0.16 - depth])  # tool z points down
    robot.model.opt.gravity[:] = 0.0  # the ball stays where it is put until the fingers reach it
    mujoco.mj_forward(robot.model, robot.data)
    robot.command_gripper(True)
    for _ in range(8):
        robot.step(tcp, HOME_MAT)
    m, d = robot.model, robot.data
    touching = set()
    for i in range(d.ncon):
        names = {
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g])
            for g in (d.contact[i].geom1, d.contact[i].geom2)
        }
        if "ball/" in names:
            touching |= {n.split("/")[-1] for n in names if n != "ball/"}
    return touching, robot.gripper_opening()


def mjcf_ball(radius):
    from dm_control import mjcf

    root = mjcf.RootElement(model="ball")
    root.worldbody.add("geom", type="sphere", size=(radius,), mass=0.05, contype=1, conaffinity=3)
    return root


def test_compliant_gripper_pinches_small_objects_with_the_fingertips():
    touching, opening = _close_on(radius=0.012, depth=0.16)
    assert {"distal_left", "distal_right"} <= touching
    assert not touching & {"proximal_left", "proximal_right"}
    assert 0.05 < opening < 0.9


def test_compliant_gripper_envelops_large_objects():
    """A large object is wrapped: proximal segments (and the palm) touch it as well as the fingertips."""
    touching, _ = _close_on(radius=0.028, depth=0.12)
    assert {"distal_left", "distal_right"} <= touching
    assert touching & {"proximal_left", "proximal_right"}
    assert len(touching) >= 4


def test_compliant_gripper_closes_on_nothing_to_zero_opening():
    """`opening_range` holds the tendon length of an empty closure (fingertips meet the other finger)."""
    touching, opening = _close_on(radius=0.004, depth=0.40)  # a speck far below the fingers: nothing to grasp
    assert not touching and opening < 0.03


def test_compliant_gripper_springs_back_open():
    robot = _robot(arms.ur5e_like(), grippers.compliant_gripper())
    tcp = np.array([0.5, 0.0, 0.3])
    robot.set_arm_configuration(robot.solve_ik(tcp, HOME_MAT, robot.arm.home_qpos))
    robot.command_gripper(True)
    for _ in range(6):
        robot.step(tcp, HOME_MAT)
    assert robot.gripper_opening() < 0.05
    robot.command_gripper(False)
    for _ in range(8):
        robot.step(tcp, HOME_MAT)
    assert robot.gripper_opening() > 0.95


@pytest.mark.parametrize("obs_mode", ["state", "pixels"])
def test_observation_split_per_task(env_id, obs_mode):
    """Gripper: wrist + proprio only; arm: its scene camera(s) + wrist + proprio (DESIGN §2.2)."""
    env = envs.make(env_id, obs_mode=obs_mode, **SMALL)
    obs, _ = env.reset(seed=0)
    if obs_mode == "state":
        assert set(obs["gripper"]) == {"wrist_state", "proprio"}
        assert set(obs["arm"]) == {"scene_state", "wrist_state", "proprio"}
        n_objects = len(env.task.object_names())
        assert obs["arm"]["scene_state"].shape[0] >= 3 * n_objects + 3  # every object's position + the target
        # the gripper's features end with the target in the TCP frame (what its wrist camera would show)
        target_in_tcp = env.robot.tcp_mat.T @ (env.task.target_pos() - env.robot.tcp_pos)
        np.testing.assert_allclose(obs["gripper"]["wrist_state"][-3:], target_in_tcp, atol=1e-5)
    else:
        assert set(obs["gripper"]) == {"wrist", "proprio"}
        assert set(obs["arm"]) == {*env.scene_camera_keys, "wrist", "proprio"}
        for key in env.scene_camera_keys:
            assert not np.array_equal(obs["arm"][key], obs["arm"]["wrist"])
    expected = {"block_relocation_v0": ["head"]}.get(env_id, ["side"])
    assert env.scene_camera_keys == expected
    proprio = 18 if env.task.config.gripper_force_in_proprio else 17  # + the commanded gripper state
    assert obs["arm"]["proprio"].shape == obs["gripper"]["proprio"].shape == (proprio,)
    env.close()
