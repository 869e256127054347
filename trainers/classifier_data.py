"""Frames for the success classifier (docs/design.md §6): labelled scene frames from the scripted expert in the
sim (ground truth labels them) or from pixel-mode demo files (each labelled by the r_task of its step)."""

from __future__ import annotations

import numpy as np

import envs
from harc_marl.hil.classifier import window


def goal_window(env_id: str, camera: str, frame_size: int, size: int) -> tuple[int, int, int, int]:
    """A `size` px square of the camera's `frame_size` px frame around the task's goal (its projection, with
    more room above it, where the gripper comes from): the classifier's crop (`--crop auto`, sim only)."""
    import mujoco

    env = envs.make(env_id, obs_mode="state")
    env.reset(seed=0)
    m, d = env.robot.model, env.robot.data
    name = next(c for c in env.task.config.scene_cameras if c.split("/")[-1] == camera)
    cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, name)
    p = d.cam_xmat[cid].reshape(3, 3).T @ (env.world.target_pos() - d.cam_xpos[cid])  # camera frame, looks along -z
    f = 0.5 * frame_size / np.tan(np.deg2rad(m.cam_fovy[cid]) / 2)
    u, v = frame_size / 2 + f * p[0] / -p[2], frame_size / 2 - f * p[1] / -p[2]
    env.close()
    x = int(np.clip(round(u - size / 2), 0, frame_size - size))
    y = int(np.clip(round(v - 0.6 * size), 0, frame_size - size))
    return x, y, size, size


def record_frames(
    env_id: str,
    episodes: int,
    seed: int,
    camera: str,
    image_size: int,
    visual_randomization: bool,
    random_share: float = 0.3,
    after_success: int = 15,
    decoy_share: float = 0.4,
    frame_size: int | None = None,
    crop: tuple[int, int, int, int] | None = None,
    wrist: bool = False,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """(frames (N, H, W, 3) uint8, labels (N,) 0/1, counts) from `episodes` expert episodes of seeds seed, seed+1...;
    each frame is the camera's `frame_size` px picture cropped to `crop` and resized to `image_size` (with
    `wrist`, the wrist camera's frame beside it in the channels: (N, H, W, 6))."""
    env = envs.make(env_id, obs_mode="state", visual_randomization=visual_randomization)
    if camera not in env.scene_camera_keys:
        raise ValueError(f"{env_id} has no scene camera {camera!r}; it has {env.scene_camera_keys}")
    cam = env.world.camera(camera, frame_size or image_size)
    wrist_cam = env.world.camera("wrist", image_size) if wrist else None
    expert, rng = envs.make_expert(env), np.random.default_rng(seed)
    frames, labels = [], []
    successes = 0

    def grab() -> None:
        x = window(cam.read()[0], crop, image_size)
        frames.append(np.concatenate([x, wrist_cam.read()[0]], axis=-1) if wrist else x)
        labels.append(int(env.world.success()))

    cfg = env.task.config

    def to(target: np.ndarray, gripper: int) -> None:
        """One step of the open gripper toward a TCP target (a P-controller in action units)."""
        arm = np.clip((target - env.robot.state().tcp_pos) / cfg.action_pos_scale, -1, 1)
        tilt = rng.normal(0, 0.3, 3) * [1, 1, 0.5]
        env.step({"arm": np.concatenate([arm, tilt]).astype(np.float32), "gripper": np.int64(gripper)})
        grab()

    for ep in range(episodes):
        env.reset(seed=seed + ep)
        expert.reset()
        grab()
        if rng.random() < decoy_share:  # the empty gripper at the goal: never a success (a hard negative)
            goal = env.world.target_pos()
            for _ in range(int(rng.integers(15, 35))):
                if not env.agents:
                    break
                aim = goal + np.array([*rng.uniform(-0.05, 0.05, 2), rng.uniform(0.0, 0.12)])  # down to the table
                to(aim, int(rng.choice([0, 1])))
            expert.reset()
        noisy_from = int(rng.integers(10, 80)) if rng.random() < random_share else -1
        t, info = 0, {}
        while env.agents:
            if 0 <= noisy_from <= t < noisy_from + 15:
                action = {"arm": rng.uniform(-1, 1, 6).astype(np.float32), "gripper": np.int64(rng.integers(3))}
            else:
                action = expert.act()
            _, _, _, _, infos = env.step(action)
            info = infos["arm"]
            grab()
            t += 1
        if info.get("is_success"):
            successes += 1
            robot = env.robot
            for _ in range(after_success):  # back away from the placed object: the frames success ends on
                s = robot.state()
                robot.command_pose(s.tcp_pos + np.array([0.0, 0.0, 0.015]) + rng.normal(0, 0.004, 3), s.tcp_mat)
                grab()
    env.close()
    y = np.asarray(labels, np.int64)
    counts = {"episodes": episodes, "expert_successes": successes, "frames": len(y), "success_frames": int(y.sum())}
    return np.stack(frames), y, counts


def frames_from_demos(
    paths: list[str], camera: str, image_size: int, crop, wrist: bool = False
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per episode of the demo files: (frames after each step, windowed; labels = that step's r_task)."""
    from harc_marl.data.demos import read_header
    from harc_marl.data.safe_io import open_npz

    episodes = []
    for path in paths:
        header = read_header(path)
        if camera not in header["obs_spec"]:
            raise ValueError(f"{path}: no camera {camera!r} in its observations {sorted(header['obs_spec'])}")
        if wrist and "wrist" not in header["obs_spec"]:
            raise ValueError(f"{path}: no wrist camera in its observations {sorted(header['obs_spec'])}")
        with open_npz(path, "harc-demos file") as z:
            frames, r_task, lengths = z[f"frame/{camera}"], z["field/r_task"], z["episode_lengths"]
            wrists = z["frame/wrist"] if wrist else None
        f0 = t0 = 0
        for n in lengths:
            x = np.stack([window(f, crop, image_size) for f in frames[f0 + 1 : f0 + n + 1]])
            if wrist:
                w = np.stack([window(f, None, image_size) for f in wrists[f0 + 1 : f0 + n + 1]])
                x = np.concatenate([x, w], axis=-1)
            episodes.append((x, (r_task[t0 : t0 + n] > 0.5).astype(np.int64)))
            f0, t0 = f0 + n + 1, t0 + n
    return episodes


def sim_frames(env_id: str, episodes: int, seed: int, camera: str, image_size: int, visuals: str, **shape):
    """`record_frames` of `episodes` episodes with nominal (`off`) or randomized (`on`) visuals, or `mix`: the
    first half nominal, the rest randomized; (frames, labels, counts). `shape`: record_frames' frame_size,
    crop and wrist."""
    if visuals != "mix":
        return record_frames(env_id, episodes, seed, camera, image_size, visuals == "on", **shape)
    half = max(1, episodes // 2)
    a = record_frames(env_id, half, seed, camera, image_size, False, **shape)
    b = record_frames(env_id, max(1, episodes - half), seed + half, camera, image_size, True, **shape)
    counts = {k: a[2][k] + b[2][k] for k in a[2]}
    return np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1]]), counts
