"""Train the success classifier of a task (docs/design.md §6) on scene frames labelled while demos are recorded.

    python -m trainers.train_classifier --env tennis_ball_pnp_v0 --out runs/classifier/tennis.pt
    python -m trainers.harc --env tennis_ball_pnp_v0 --reward classifier --classifier runs/classifier/tennis.pt
    python -m trainers.train_classifier --env tennis_ball_pnp_v0 --demos a.npz,b.npz --crop 40,10,64,64

With `--demos` (a real robot's path), the frames are the scene camera of pixel-mode demo files recorded with
`--reward human` (or any reward), each labelled by the r_task of the step that led to it; the files' last
episodes are the validation and held-out sets, and `--crop` is given by hand (no sim to project the goal).

Frames come from the scripted expert's episodes (sometimes with a stretch of random actions, so failures
and odd states are seen too; sometimes first taking the empty, open gripper to the goal, the cheapest
state a learning policy finds that looks like success from the camera) and, after each success, from
the arm backing away from the placed object (the frames a successful episode ends on). In the sim,
ground truth labels every frame; on a real robot the same recorder is used with a person's key presses.
The decision threshold is the one with the best accuracy on validation episodes (`--threshold auto`; a
false success is worse than one found a step late, and the balanced loss leans toward saying success).
Held-out episodes (other seeds again) measure accuracy, balanced accuracy and the rates on success and
non-success frames; the figures go to `<out>.json`, the training frames to `<out>.data.npz` (a run with
`--review-rate` fine-tunes on them and its reviewed claims).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import NamedTuple

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch  # noqa: E402

import envs  # noqa: E402
from envs.registry import task_class  # noqa: E402
from harc_marl.cli import HelpFormatter, Parser  # noqa: E402
from harc_marl.hil.claims import save_training_frames  # noqa: E402
from harc_marl.hil.classifier import SuccessClassifier, train_classifier  # noqa: E402
from trainers.classifier_data import frames_from_demos, goal_window, record_frames, sim_frames  # noqa: E402


def scores(prob: np.ndarray, labels: np.ndarray, threshold: float) -> dict:
    pred = prob > threshold
    pos, neg = labels == 1, labels == 0
    tpr = float(pred[pos].mean()) if pos.any() else float("nan")
    tnr = float((~pred[neg]).mean()) if neg.any() else float("nan")
    return {
        "accuracy": float((pred == pos).mean()),
        "balanced_accuracy": (tpr + tnr) / 2,
        "true_positive_rate": tpr,
        "true_negative_rate": tnr,
        "false_positives": int((pred & neg).sum()),
        "false_negatives": int((~pred & pos).sum()),
    }


def choose_threshold(p_val: np.ndarray, y_val: np.ndarray, fixed: float | None) -> float:
    """`fixed`, or the threshold in 0.50..0.99 with the best validation accuracy (the lowest among ties)."""
    if fixed is not None:
        return fixed
    grid = [round(float(t), 2) for t in np.arange(0.5, 0.991, 0.01)]
    return max(grid, key=lambda t: (scores(p_val, y_val, t)["accuracy"], -t))


def save_with_report(clf: SuccessClassifier, out: Path, report: dict, frames: np.ndarray, labels: np.ndarray) -> None:
    """The checkpoint at `out`, its figures at `out` with the suffix .json and its training frames at .data.npz
    (what a run's claim review fine-tunes on, harc_marl/hil/claims.py)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    clf.save(out)
    save_training_frames(out, frames, labels)
    out.with_suffix(".json").write_text(json.dumps(report, indent=2))


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m trainers.train_classifier", description=__doc__.split("\n\n")[0], formatter_class=HelpFormatter
    )
    p.add_argument("--env", default="tennis_ball_pnp_v0", choices=envs.ENV_IDS)
    p.add_argument("--out", default="", help="checkpoint path (default runs/classifier/<env>.pt)")
    p.add_argument("--episodes", type=int, default=80, help="training episodes (seeds 0..)")
    p.add_argument("--val-episodes", type=int, default=20, help="episodes that choose the threshold (seeds 50000..)")
    p.add_argument("--eval-episodes", type=int, default=30, help="held-out episodes (seeds 100000..)")
    p.add_argument("--camera", default="", help="scene camera key (default: the task's first)")
    p.add_argument("--image-size", type=int, default=64, help="px of the network's input")
    p.add_argument("--frame-size", type=int, default=128, help="px of the camera frame it is cropped from")
    p.add_argument(
        "--crop",
        default="auto",
        help="x,y,width,height of the frame the classifier sees; auto: a square around the goal; none: all",
    )
    p.add_argument("--crop-size", type=int, default=48, help="px of the auto crop")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--threshold", default="auto", help="P(success) above which the episode succeeds, or auto")
    p.add_argument(
        "--visual-randomization",
        default="mix",
        choices=["off", "on", "mix"],
        help="frames with nominal visuals, randomized ones, or half of the episodes each",
    )
    p.add_argument(
        "--wrist", action="store_true", help="the wrist camera beside the scene crop (both of the task's cameras)"
    )
    p.add_argument("--demos", default="", help="comma-separated pixel-mode demo files to learn from (no sim)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    return p


class Settings(NamedTuple):
    args: argparse.Namespace
    camera: str
    crop: tuple[int, int, int, int] | None
    threshold: float | None  # None: chosen on the validation episodes
    out: Path


def parse(p: argparse.ArgumentParser, argv: list[str] | None) -> Settings:
    """The arguments checked (a bad one is one line through `p.error`), the camera and crop resolved."""
    args = p.parse_args(argv)
    if min(args.episodes, args.val_episodes, args.eval_episodes) < 1:
        p.error("--episodes, --val-episodes and --eval-episodes must be >= 1")
    try:
        fixed = None if args.threshold == "auto" else float(args.threshold)
    except ValueError:
        p.error(f"--threshold must be a number in (0, 1) or auto, got {args.threshold!r}")
    if fixed is not None and not 0 < fixed < 1:
        p.error(f"--threshold must be in (0, 1), got {fixed}")
    camera = args.camera or task_class(args.env).default_config().scene_cameras[0].split("/")[-1]
    if args.demos and args.crop == "auto":
        p.error("--crop auto projects the sim's goal; with --demos give --crop x,y,width,height or none")
    if args.crop == "auto":
        crop = goal_window(args.env, camera, args.frame_size, args.crop_size)
    elif args.crop == "none":
        crop = None
    else:
        try:
            crop = tuple(int(v) for v in args.crop.split(","))
            assert len(crop) == 4
        except (ValueError, AssertionError):
            p.error(f"--crop must be auto, none or x,y,width,height, got {args.crop!r}")
    return Settings(args, camera, crop, fixed, Path(args.out or f"runs/classifier/{args.env}.pt"))


def main(argv: list[str] | None = None) -> int:
    s = parse(build_parser(), argv)
    torch.set_num_threads(s.args.threads)
    if s.args.demos:
        return train_from_demos(s.args, s.camera, s.crop, s.threshold, s.out)
    return train_from_sim(s, argv)


def train_from_sim(s: Settings, argv: list[str] | None) -> int:
    """Expert episodes in the sim, labelled by ground truth: training, validation and held-out seeds."""
    args, camera, crop, fixed, out = s
    t0 = time.time()
    shape = {"frame_size": args.frame_size, "crop": crop, "wrist": args.wrist}
    x, y, train_counts = sim_frames(
        args.env, args.episodes, args.seed, camera, args.image_size, args.visual_randomization, **shape
    )
    x_val, y_val, val_counts = sim_frames(
        args.env, args.val_episodes, 50_000 + args.seed, camera, args.image_size, args.visual_randomization, **shape
    )
    held_out = {
        visuals: record_frames(
            args.env, args.eval_episodes, 100_000 + args.seed, camera, args.image_size, visuals == "on", **shape
        )
        for visuals in (("off", "on") if args.visual_randomization == "mix" else (args.visual_randomization,))
    }
    eval_counts = {v: c for v, (_, _, c) in held_out.items()}
    print(f"frames: train {train_counts}, validation {val_counts}, held-out {eval_counts} ({time.time() - t0:.0f} s)")
    if y.sum() == 0:
        print("no success frame was recorded: the expert never succeeded", file=sys.stderr)
        return 1
    net = train_classifier(x, y, epochs=args.epochs, seed=args.seed)
    clf = SuccessClassifier(
        net, camera, args.image_size, 0.5, env_id=args.env, frame_size=args.frame_size, crop=crop, wrist=args.wrist
    )
    p_val = clf.probability(x_val)
    threshold = clf.threshold = choose_threshold(p_val, y_val, fixed)
    report = {
        "env": args.env,
        "camera": camera,
        "image_size": args.image_size,
        "frame_size": args.frame_size,
        "crop": None if crop is None else list(crop),
        "wrist": args.wrist,
        "threshold": threshold,
        "threshold_chosen_on": "validation accuracy" if fixed is None else "--threshold",
        "visual_randomization": args.visual_randomization,
        "train": {**train_counts, **scores(clf.probability(x), y, threshold)},
        "validation": {**val_counts, **scores(p_val, y_val, threshold)},
        "held_out": {
            f"visual_randomization_{v}": {**c, **scores(clf.probability(xe), ye, threshold)}
            for v, (xe, ye, c) in held_out.items()
        },
        "seconds": round(time.time() - t0, 1),
        "command": "python -m trainers.train_classifier " + " ".join(argv if argv is not None else sys.argv[1:]),
    }
    save_with_report(clf, out, report, x, y)
    for name, h in report["held_out"].items():
        print(
            f"threshold {threshold:.2f}; held-out, {name}: accuracy {h['accuracy']:.4f}, balanced "
            f"{h['balanced_accuracy']:.4f} (success frames {h['true_positive_rate']:.3f}, others "
            f"{h['true_negative_rate']:.3f}; {h['success_frames']} of {h['frames']} frames are successes)"
        )
    print(f"-> {out}")
    return 0


def train_from_demos(args, camera: str, crop, fixed: float | None, out: Path) -> int:
    """The `--demos` path: split the files' episodes 70 / 15 / 15 into training, validation and held-out."""
    from harc_marl.data.demos import read_header

    paths = args.demos.split(",")
    frame_size = read_header(paths[0])["obs_spec"][camera][0][0]
    episodes = frames_from_demos(paths, camera, args.image_size, crop, wrist=args.wrist)
    if len(episodes) < 3:
        print(
            f"--demos: {len(episodes)} episodes; at least 3 are needed (train, validation, held-out)", file=sys.stderr
        )
        return 2
    n_val = n_test = max(1, len(episodes) * 15 // 100)
    parts = episodes[: -n_val - n_test], episodes[-n_val - n_test : -n_test], episodes[-n_test:]
    (x, y), (x_val, y_val), (x_eval, y_eval) = (
        (np.concatenate([e[0] for e in part]), np.concatenate([e[1] for e in part])) for part in parts
    )
    if y.sum() == 0:
        print("--demos: no frame is labelled success (r_task = 1) in the training episodes", file=sys.stderr)
        return 1
    net = train_classifier(x, y, epochs=args.epochs, seed=args.seed)
    clf = SuccessClassifier(
        net, camera, args.image_size, 0.5, env_id=args.env, frame_size=frame_size, crop=crop, wrist=args.wrist
    )
    clf.threshold = choose_threshold(clf.probability(x_val), y_val, fixed)
    report = {
        "env": args.env,
        "demos": paths,
        "camera": camera,
        "crop": None if crop is None else list(crop),
        "threshold": clf.threshold,
        "train": {"frames": len(y), "success_frames": int(y.sum()), **scores(clf.probability(x), y, clf.threshold)},
        "held_out": {
            "frames": len(y_eval),
            "success_frames": int(y_eval.sum()),
            **scores(clf.probability(x_eval), y_eval, clf.threshold),
        },
    }
    save_with_report(clf, out, report, x, y)
    print(f"threshold {clf.threshold:.2f}; held-out accuracy {report['held_out']['accuracy']:.4f} -> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
