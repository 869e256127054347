"""The PettingZoo parallel env that exposes any task as the agents "arm" and "gripper" (DESIGN §2.2-2.3).

Both agents act every 10 Hz step: the arm with a 6-D delta pose, the gripper with open / stay / close.
The team reward is r_task + r_grasp, with its parts and the grasp potentials in `infos` from `reset()` on.
The env talks to a `World` (its `Robot`, cameras and the task's judge, docs/design.md §6): the MuJoCo
sim by default, a robot server over HTTP with `backend="real"`. This module imports neither.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import TYPE_CHECKING

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from envs.geometry import euler_xyz_to_mat, mat_to_euler_xyz, rot6d
from envs.interfaces import CLOSE, OPEN, STAY, World
from envs.options import RENDER_MODES, check_options

if TYPE_CHECKING:
    from envs.tasks.base import Task

logger = logging.getLogger(__name__)

ARM, GRIPPER = "arm", "gripper"
HOME_MAT = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # tool z pointing down


class HarcParallelEnv(ParallelEnv):
    """A manipulation task as a two-agent PettingZoo `ParallelEnv` (DESIGN §2.2)."""

    metadata = {"render_modes": list(RENDER_MODES), "name": "harc_env", "render_fps": 10, "is_parallelizable": True}

    def __init__(
        self,
        task: Task,
        world: World | None = None,
        obs_mode: str = "state",
        image_size: int = 64,
        visual_randomization: bool = False,
        image_noise_std: float = 0.0,
        max_cycles: int | None = None,
        render_mode: str | None = None,
        shaping_gamma: float = 0.97,
        switch_penalty: float = -0.02,
        render_size: tuple[int, int] = (480, 640),
        gripper_command_in_proprio: bool = True,
        proprio_noise_std: float = 0.0,
        state_noise_std: float = 0.0,
        success=None,
        success_steps: int = 1,
    ):
        check_options(
            obs_mode=obs_mode,
            image_size=image_size,
            visual_randomization=visual_randomization,
            image_noise_std=image_noise_std,
            max_cycles=max_cycles,
            render_mode=render_mode,
            shaping_gamma=shaping_gamma,
            switch_penalty=switch_penalty,
            render_size=render_size,
            gripper_command_in_proprio=gripper_command_in_proprio,
            proprio_noise_std=proprio_noise_std,
            state_noise_std=state_noise_std,
            success_steps=success_steps,
        )
        self.task = task
        cfg = task.config
        self.obs_mode, self.image_size = obs_mode, int(image_size)
        self.visual_randomization, self.image_noise_std = bool(visual_randomization), float(image_noise_std)
        self.max_cycles = int(max_cycles) if max_cycles is not None else cfg.max_cycles
        # success counts once the task's test has held this many steps in a row (1: at once)
        self.success_steps = int(success_steps)
        self.success_streak = 0
        self.render_mode, self.render_size = render_mode, tuple(render_size)
        self.shaping_gamma, self.switch_penalty = float(shaping_gamma), float(switch_penalty)
        self.gripper_command_in_proprio = bool(gripper_command_in_proprio)
        self.proprio_noise_std, self.state_noise_std = float(proprio_noise_std), float(state_noise_std)
        self.metadata = {**self.metadata, "name": f"{task.name}_v0"}

        self.home_pos, self.home_mat = np.array(cfg.home_tcp_pos), HOME_MAT
        if world is None:
            world = task.make_world(self.home_pos, self.home_mat, visual_randomization=self.visual_randomization)
        self.world = world
        self.robot = world.robot
        self._ws_low, self._ws_high = np.array(cfg.workspace_low), np.array(cfg.workspace_high)
        # observation keys of the scene cameras: the camera name without its model prefix ("arm/head" -> "head")
        self.scene_camera_keys = [cam.split("/")[-1] for cam in cfg.scene_cameras]
        self._cameras: dict = {}
        # r_task's source (docs/design.md §6): the world's ground truth (None), or a detector passed in (the
        # success classifier or a human key, built by the trainers from harc_marl.hil.success): a callable
        # success(env) -> bool, with optional reset() at every episode start and check(env) once here
        if success is not None and not callable(success):
            raise ValueError(f"success must be a callable success(env) -> bool or None, got {success!r}")
        self.success_detector = success
        if hasattr(self.success_detector, "check"):
            self.success_detector.check(self)

        self.possible_agents = [ARM, GRIPPER]
        self.agents: list[str] = []
        self._has_reset = False
        self._rng = np.random.default_rng()
        self.gripper_closed = False
        self.num_cycles = 0
        self._human_warned = False
        self._reset_sim(self._rng)
        obs = self._observations()
        self._obs_spaces = {
            a: spaces.Dict({k: self._space_for(v) for k, v in obs[a].items()}) for a in self.possible_agents
        }
        self._act_spaces = {ARM: spaces.Box(-1.0, 1.0, (6,), np.float32), GRIPPER: spaces.Discrete(3)}
        n_state = self.state().shape[0]
        self.state_space = spaces.Box(-np.inf, np.inf, (n_state,), np.float32)

    @property
    def operator_defaults(self) -> dict:
        """The task's defaults for the scripted operator's rule (DESIGN §2.4)."""
        c = self.task.config
        return {
            "patience": c.operator_patience,
            "takeover": c.operator_takeover,
            "loss_patience": c.operator_loss_patience,
            "deadline": c.operator_deadline,
        }

    # ------------------------------------------------------------------ spaces
    @staticmethod
    def _space_for(value: np.ndarray) -> spaces.Box:
        if value.dtype == np.uint8:
            return spaces.Box(0, 255, value.shape, np.uint8)
        return spaces.Box(-np.inf, np.inf, value.shape, np.float32)

    def _known(self, agent: str) -> str:
        if agent not in self._act_spaces:
            raise ValueError(f"unknown agent {agent!r}; the agents are {self.possible_agents}")
        return agent

    def observation_space(self, agent: str) -> gymnasium.Space:
        return self._obs_spaces[self._known(agent)]

    def action_space(self, agent: str) -> gymnasium.Space:
        return self._act_spaces[self._known(agent)]

    @property
    def np_random(self) -> np.random.Generator:
        """The env's random stream (seeded by `reset(seed=...)`), as Gymnasium and SuperSuit expect."""
        return self._rng

    # ------------------------------------------------------------------ reset / step
    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed must be None or an int >= 0, got {seed!r}")
            self._rng = np.random.default_rng(int(seed))
        self._has_reset = True
        self._reset_sim(self._rng)
        if hasattr(self.success_detector, "reset"):
            self.success_detector.reset()
        self.agents = list(self.possible_agents)
        phi = self._potential()
        info = self._info(0.0, 0.0, phi, phi, 0.0, False)
        return self._observations(), {a: dict(info) for a in self.agents}

    def _reset_sim(self, rng: np.random.Generator) -> None:
        """The world's episode setup (sim: visuals, then objects), then the TCP's random start pose."""
        cfg = self.task.config
        self.world.begin_episode(rng)
        offset = rng.uniform(-cfg.ee_xy_range, cfg.ee_xy_range, size=2)
        yaw = rng.uniform(-cfg.ee_yaw_range, cfg.ee_yaw_range)
        pos = self.home_pos + np.array([offset[0], offset[1], 0.0])
        mat = euler_xyz_to_mat((0.0, 0.0, yaw)) @ self.home_mat
        self.robot.reset(pos, mat)
        self.gripper_closed = False
        self.num_cycles = 0
        self.success_streak = 0
        self._noise_rng = np.random.default_rng(rng.integers(2**63))

    def step(self, actions):
        if not self.agents:
            if not self._has_reset:
                raise ValueError("step() called before reset(): call reset() first")
            raise ValueError("step() called on a finished episode: call reset() first")
        arm_action, grip_action = self._validate(actions)
        cfg, robot = self.task.config, self.robot
        phi = self._potential()
        flip = (grip_action == CLOSE and not self.gripper_closed) or (grip_action == OPEN and self.gripper_closed)
        if grip_action != STAY:
            self.gripper_closed = grip_action == CLOSE
        robot.command_gripper(self.gripper_closed)
        now = robot.state()
        target_pos, target_mat = self._clip_target(
            now.tcp_pos + arm_action[:3] * cfg.action_pos_scale,
            euler_xyz_to_mat(arm_action[3:] * cfg.action_rot_scale) @ now.tcp_mat,
        )
        robot.command_pose(target_pos, target_mat)
        self.num_cycles += 1
        phi_next = self._potential()
        test = self.world.success() if self.success_detector is None else self.success_detector(self)
        self.success_streak = self.success_streak + 1 if test else 0
        success = self.success_streak >= self.success_steps  # a stable success, not a passing moment
        penalty = self.switch_penalty if flip else 0.0
        r_task = 1.0 if success else 0.0
        r_grasp = self.shaping_gamma * phi_next - phi + penalty
        info = self._info(r_task, r_grasp, phi, phi_next, penalty, success)
        if self.success_detector is not None and self.world.has_ground_truth:
            info["true_success"] = float(self.world.success())  # what the detector is measured against
        # the time limit, or the object out of the arm's reach (nothing left to do in this episode)
        truncated = (not success) and (self.num_cycles >= self.max_cycles or info["object_in_workspace"] < 0.5)
        agents = self.agents
        obs = self._observations()
        rewards = {a: r_task + r_grasp for a in agents}
        terminations = {a: success for a in agents}
        truncations = {a: truncated for a in agents}
        infos = {a: dict(info) for a in agents}
        if success or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _validate(self, actions) -> tuple[np.ndarray, int]:
        """Check a joint action before anything is simulated (DESIGN §2.2)."""
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        for agent in self.agents:
            if agent not in actions or actions[agent] is None:
                raise ValueError(f"missing action for agent {agent!r}")
        unknown = set(actions) - set(self.possible_agents)
        if unknown:
            raise ValueError(f"actions for unknown agents {sorted(map(str, unknown))}; agents are {self.agents}")
        arm = np.asarray(actions[ARM])
        if arm.shape != (6,):
            raise ValueError(f"agent 'arm': action must have shape (6,), got {arm.shape}")
        if not np.issubdtype(arm.dtype, np.floating):
            raise ValueError(f"agent 'arm': action dtype must be floating, got {arm.dtype}")
        if not np.all(np.isfinite(arm)):
            raise ValueError(f"agent 'arm': action contains NaN or inf: {arm.tolist()}")
        grip = np.asarray(actions[GRIPPER])
        if grip.shape not in ((), (1,)):
            raise ValueError(f"agent 'gripper': action must be a scalar, got shape {grip.shape}")
        if not np.issubdtype(grip.dtype, np.integer):
            raise ValueError(f"agent 'gripper': action dtype must be an integer, got {grip.dtype}")
        g = int(grip.reshape(()))
        if g not in (OPEN, STAY, CLOSE):
            raise ValueError(f"agent 'gripper': action must be 0 (open), 1 (stay) or 2 (close), got {g}")
        return np.clip(arm.astype(np.float64), -1.0, 1.0), g

    def _clip_target(self, pos: np.ndarray, mat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clip the commanded TCP pose to the workspace box, the reach radius and the tilt/yaw limits."""
        cfg = self.task.config
        pos = np.clip(pos, self._ws_low, self._ws_high)
        r = np.linalg.norm(pos[:2])
        if r > cfg.max_reach:
            pos[:2] *= cfg.max_reach / r
        roll, pitch, yaw = mat_to_euler_xyz(mat @ self.home_mat.T)
        rpy = np.clip(
            [roll, pitch, yaw], [-cfg.max_tilt, -cfg.max_tilt, -cfg.max_yaw], [cfg.max_tilt, cfg.max_tilt, cfg.max_yaw]
        )
        return pos, euler_xyz_to_mat(rpy) @ self.home_mat

    # ------------------------------------------------------------------ rewards
    def _potential(self) -> float:
        """Phi(s), the task's grasp potential (DESIGN §2.3)."""
        return self.world.potential()

    def _info(self, r_task, r_grasp, phi, phi_next, penalty, success) -> dict:
        return {
            "reward_task": float(r_task),
            "reward_grasp": float(r_grasp),
            "potential": float(phi),
            "next_potential": float(phi_next),
            "switch_penalty": float(penalty),
            "is_success": float(success),
            "progress": float(self.world.progress()),
            "stage": float(self.world.stage()),
            "object_in_workspace": float(self.world.object_in_workspace()),
            "over_goal": float(self.world.over_goal()),  # NaN where the world cannot know
        }

    # ------------------------------------------------------------------ observations
    def proprio(self) -> np.ndarray:
        """TCP pos (3), 6-D rotation (6), linear and angular velocity (6), opening (1), force (1, optional),
        and, with `gripper_command_in_proprio` (default), the commanded gripper state (1: 0 open, 1 closed).

        `proprio_noise_std` adds Gaussian noise to the measured entries (not to the command, which the
        robot knows exactly)."""
        r = self.robot.state()
        parts = [r.tcp_pos, rot6d(r.tcp_mat), r.tcp_vel, [r.gripper_opening]]
        if self.task.config.gripper_force_in_proprio:
            parts.append([r.gripper_force])
        measured = self._noisy(np.concatenate(parts), self.proprio_noise_std)
        if self.gripper_command_in_proprio:
            measured = np.append(measured, float(self.gripper_closed))
        return measured.astype(np.float32)

    def _noisy(self, x: np.ndarray, std: float) -> np.ndarray:
        """x plus seeded Gaussian noise (the episode's noise stream, like `image_noise_std`)."""
        return x + self._noise_rng.normal(0.0, std, x.shape) if std > 0 else x

    def _state_features(self) -> tuple[np.ndarray, np.ndarray]:
        """Privileged features (DESIGN §2.2): object poses + target in the base frame for the arm; object
        poses + target in the TCP frame for the gripper (what its wrist camera would show).

        Rotations are left out for objects whose orientation carries no task information (a ball).
        `state_noise_std` adds Gaussian noise to every feature.
        """
        r = self.robot.state()
        tcp, tcp_mat = r.tcp_pos, r.tcp_mat
        scene, wrist = [], []
        with_rotation = self.task.config.object_orientation_in_state
        for i, (p, m) in enumerate(self.world.objects()):
            scene.append(p)
            wrist.append(tcp_mat.T @ (p - tcp))
            if with_rotation[i]:
                scene.append(rot6d(m))
                wrist.append(rot6d(tcp_mat.T @ m))
        target = self.world.target_pos()
        scene.append(target)
        wrist.append(tcp_mat.T @ (target - tcp))
        std = self.state_noise_std
        return (
            self._noisy(np.concatenate(scene), std).astype(np.float32),
            self._noisy(np.concatenate(wrist), std).astype(np.float32),
        )

    def _camera_image(self, key: str) -> np.ndarray:
        if key not in self._cameras:
            self._cameras[key] = self.world.camera(key, self.image_size)
        img, _ = self._cameras[key].read()
        if self.image_noise_std > 0:
            noise = self._noise_rng.normal(0.0, self.image_noise_std, img.shape)
            img = np.clip(img + noise, 0, 255).astype(np.uint8)
        return img

    def _observations(self) -> dict:
        proprio = self.proprio()
        if self.obs_mode == "pixels":
            wrist = self._camera_image("wrist")
            arm = {key: self._camera_image(key) for key in self.scene_camera_keys}
            arm.update(wrist=wrist, proprio=proprio)
            return {ARM: arm, GRIPPER: {"wrist": wrist, "proprio": proprio}}
        scene, wrist = self._state_features()
        return {
            ARM: {"scene_state": scene, "wrist_state": wrist, "proprio": proprio},
            GRIPPER: {"wrist_state": wrist, "proprio": proprio},
        }

    def state(self) -> np.ndarray:
        """Flat privileged state: TCP pose and velocity, gripper, every object's pose and velocity, target."""
        return self.world.flat_state(self.gripper_closed)

    # ------------------------------------------------------------------ snapshots (exact resume)
    def snapshot(self) -> dict:
        """The env's full state (physics, controller, episode counters, random streams, visuals)."""
        return {
            **self.world.snapshot(),  # "robot", "visuals" in the sim
            "gripper_closed": self.gripper_closed,
            "num_cycles": self.num_cycles,
            "success_streak": self.success_streak,
            "agents": list(self.agents),
            "rng": self._rng.bit_generator.state,
            "noise_rng": self._noise_rng.bit_generator.state,
        }

    @property
    def restorable(self) -> bool:
        """Can `restore` continue an episode exactly (the sim), or must a resumed run start a new one (real)?"""
        return self.world.restorable

    def restore(self, snap: dict) -> None:
        """Continue exactly from a `snapshot()` of an env built with the same arguments."""
        self.world.restore(snap)
        self.gripper_closed = bool(snap["gripper_closed"])
        self.num_cycles = int(snap["num_cycles"])
        self.success_streak = int(snap.get("success_streak", 0))
        self.agents = list(snap["agents"])
        self._has_reset = True
        self._rng.bit_generator.state = snap["rng"]
        self._noise_rng.bit_generator.state = snap["noise_rng"]

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode=None")
            return None
        if self.render_mode == "rgb_array":
            h, w = self.render_size
            return self.world.render(h, w)
        if not self.world.show() and not self._human_warned:
            logger.warning("render_mode='human' needs a display; none found, so nothing is shown")
            self._human_warned = True
        return None

    def close(self) -> None:
        for cam in self._cameras.values():
            cam.close()
        self._cameras.clear()
        self.world.close()
