"""A scripted pick-and-place expert on privileged state (DESIGN §2.4).

It decides from the current state (plus a short wait counter after each gripper command), so it
can take over from any state the policy left, as the scripted operator needs.
"""

from __future__ import annotations

import numpy as np

from envs.geometry import rotation_error, yaw_mat
from envs.interfaces import CLOSE, OPEN, STAY


class PickPlaceExpert:
    """Approach from above, grasp, lift, carry over the target, lower, release, retreat.

    The task names the object to move now (`active_object`), where to grasp it (`grasp_pose`) and
    where it goes (`place_object_pos`), so tasks with several objects move them one after another.
    """

    def __init__(
        self,
        env,
        hover: float = 0.10,
        carry_height: float = 0.12,
        place_clearance: float = 0.006,
        grasp_tol: float = 0.006,
        align_tol: float = 0.008,
        yaw_tol: float = 0.08,
        slide: bool = False,
    ):
        self.env = env
        self.hover, self.carry_height = hover, carry_height
        self.place_clearance, self.grasp_tol = place_clearance, grasp_tol
        self.align_tol, self.yaw_tol = align_tol, yaw_tol
        self.slide = slide  # push the object along the table at the grasp height instead of carrying it
        self._wait = 0

    def reset(self) -> None:
        self._wait = 0

    def state_dict(self) -> dict:
        return {"wait": self._wait}

    def load_state_dict(self, state: dict) -> None:
        self._wait = int(state["wait"])

    # ------------------------------------------------------------ helpers
    def _arm_action(self, tcp_target: np.ndarray, yaw: float | None = None) -> np.ndarray:
        env = self.env
        robot, cfg = env.robot, env.task.config
        dpos = (np.asarray(tcp_target) - robot.tcp_pos) / cfg.action_pos_scale
        drot = np.zeros(3)
        if yaw is not None:
            desired = yaw_mat(yaw) @ env.home_mat
            drot = rotation_error(desired, robot.tcp_mat) / cfg.action_rot_scale
        return np.clip(np.concatenate([dpos, drot]), -1.0, 1.0).astype(np.float32)

    def _yaw_error(self, yaw: float) -> float:
        desired = yaw_mat(yaw) @ self.env.home_mat
        return float(np.linalg.norm(rotation_error(desired, self.env.robot.tcp_mat)))

    def _act(self, arm: np.ndarray, gripper: int, wait: int = 0) -> dict:
        self._wait = wait
        return {"arm": arm, "gripper": np.int64(gripper)}

    # ------------------------------------------------------------ policy
    def act(self) -> dict:
        env, task, robot = self.env, self.env.task, self.env.robot
        tcp = robot.tcp_pos
        if self._wait > 0:
            self._wait -= 1
            return self._act(self._arm_action(tcp), STAY, self._wait)
        grasp_pos, grasp_yaw = task.grasp_pose()
        if task.is_grasped():
            obj, goal = task.object_pos(task.active_object()), task.place_object_pos()
            to_goal = goal - obj
            if self.slide and np.linalg.norm(to_goal[:2]) > 0.01:
                return self._act(self._arm_action(tcp + np.array([to_goal[0], to_goal[1], 0.0])), STAY)
            if self.slide:
                return self._act(self._arm_action(tcp), OPEN, wait=3)
            if np.linalg.norm(to_goal[:2]) > 0.01:
                rise = goal[2] + self.carry_height - obj[2]
                if obj[2] < goal[2] + 0.5 * self.carry_height:
                    step = np.array([0.3 * to_goal[0], 0.3 * to_goal[1], rise])  # mostly lift first
                else:
                    step = np.array([to_goal[0], to_goal[1], rise])
                return self._act(self._arm_action(tcp + step), STAY)
            if obj[2] - goal[2] > self.place_clearance:
                return self._act(self._arm_action(tcp + to_goal), STAY)
            return self._act(self._arm_action(tcp), OPEN, wait=3)
        if env.gripper_closed:
            return self._act(self._arm_action(tcp + np.array([0, 0, 0.02])), OPEN, wait=3)
        if task.object_placed():
            return self._act(self._arm_action(np.array([tcp[0], tcp[1], self.env.home_pos[2]])), STAY)
        above = grasp_pos + np.array([0.0, 0.0, self.hover])
        off_xy = np.linalg.norm(grasp_pos[:2] - tcp[:2])
        yaw_off = self._yaw_error(grasp_yaw)
        if off_xy > self.align_tol or yaw_off > self.yaw_tol:
            if tcp[2] < grasp_pos[2] + 0.6 * self.hover and off_xy > 0.02:
                wp = np.array([tcp[0], tcp[1], above[2]])  # rise before moving sideways
            else:
                wp = above if off_xy > self.align_tol else np.array([grasp_pos[0], grasp_pos[1], tcp[2]])
            return self._act(self._arm_action(wp, grasp_yaw), STAY)
        if tcp[2] - grasp_pos[2] > self.grasp_tol:
            return self._act(self._arm_action(grasp_pos, grasp_yaw), STAY)
        return self._act(self._arm_action(grasp_pos, grasp_yaw), CLOSE, wait=4)
