"""What fools the success classifier (DESIGN §6): a classifier-reward run's policy, without the operator, in the
run's env; for every episode the classifier ended, what ground truth saw (ball to goal distance, height,
speed, finger contacts), and the camera frame of the first three false ones (/tmp/fool<N>.png).

    python benchmarks/classifier_gaming.py RUN_DIR [EPISODES]
    python benchmarks/classifier_gaming.py RUN_DIR [EPISODES] --claim-lengths 3,5,10

`--claim-lengths` lets the classifier end no episode: per episode, the step at which a claim of each length
(positive frames in a row, gripper open, the grasp confirmation of the run) would have come, whether ground
truth held at that step and the ball's speed, and the first step of a true success. It shows whether the
false claims are premature ones (a ball that comes to rest on the goal a few steps later) and what a longer
claim would change.
"""

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from harc_marl.cli import HelpFormatter  # noqa: E402
from harc_marl.hil.classifier import SuccessClassifier  # noqa: E402
from harc_marl.runtime.metrics import read_jsonl  # noqa: E402
from harc_marl.runtime.trainer import load_run  # noqa: E402
from trainers.common import make_env  # noqa: E402


def main(argv=None) -> list:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("run", help="run directory of a --reward classifier run (its checkpoint and config)")
    p.add_argument("episodes", type=int, nargs="?", default=20, help="policy episodes (seeds 20000..)")
    p.add_argument("--claim-lengths", default="", help="e.g. 3,5,10: probe these claim lengths, end no episode")
    a = p.parse_args(argv)
    args = [a.run, a.episodes]
    run = load_run(args[0])
    env = make_env(run.cfg)  # the run's env: its classifier reward
    if env.success_detector is None or not hasattr(env.success_detector, "classifier"):
        p.error(f"{args[0]} was not trained with --reward classifier")
    retrained = Path(args[0]) / "classifier_retrained.pt"
    if retrained.exists():  # the run's last retrain (--review-rate): the classifier it ended with
        env.success_detector.classifier = SuccessClassifier.load(retrained)
    env.success_detector.review = None  # the policy's episodes here are not the run's claims
    claim_rates(Path(args[0]))
    if a.claim_lengths:
        try:
            lengths = sorted({int(k) for k in a.claim_lengths.split(",")})
        except ValueError:
            p.error(f"--claim-lengths takes integers like 3,5,10, got {a.claim_lengths!r}")
        if lengths[0] < 1:
            p.error(f"--claim-lengths must be >= 1, got {a.claim_lengths!r}")
        return claim_lengths(run, env, a.episodes, lengths)
    task, clf = env.task, env.success_detector.classifier
    rows = []
    for ep in range(int(args[1])):
        obs, _ = env.reset(seed=20000 + ep)
        while env.agents:
            a_c, a_d = run.policy.act(obs["arm"], obs["gripper"], greedy_gripper=True)
            obs, _, terms, _, infos = env.step({"arm": a_c, "gripper": a_d})
        info = infos["arm"]
        if terms["arm"]:
            p = task.object_pos(0)
            d = float(np.linalg.norm(p[:2] - task.target_pos()[:2]))
            contacts = env.robot.contacts_with_fingers(task.object_ids[0])
            rows.append(
                (
                    int(info["true_success"]),
                    round(d, 3),
                    round(float(p[2]), 3),
                    round(task.object_speed(0), 3),
                    contacts,
                )
            )
            if not info["true_success"] and sum(1 for r in rows if not r[0]) <= 3:
                frame, _ = env.world.camera(clf.camera, clf.frame_size).read()
                big = cv2.resize(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), (256, 256), interpolation=cv2.INTER_NEAREST)
                cv2.imwrite(f"/tmp/fool{len(rows)}.png", big)
    print(f"episodes: {args[1]}; ended by the classifier: {len(rows)}; truly successful: {sum(r[0] for r in rows)}")
    print("(true success, ball-goal xy m, ball z m, ball speed m/s, finger contacts):", rows)
    return rows


class ClaimProbe:
    """Stands in for the run's `ClassifierSuccess` (its classifier, threshold and grasp confirmation, read
    by the detector itself) and never ends an episode: it notes when a confirmed streak of positive frames
    first reached each length and what ground truth said then."""

    def __init__(self, detector, lengths: list[int]):
        self.detector, self.lengths = detector, lengths
        self.reset()

    def reset(self) -> None:
        self.detector.reset()
        self.t, self.streak, self.first, self.first_true = 0, 0, {}, None

    def check(self, env) -> None:
        self.detector.check(env)

    def __call__(self, env) -> bool:
        self.t += 1
        positive, _ = self.detector.read(env)
        self.streak = self.streak + 1 if positive and self.detector.confirmed() else 0
        truth = bool(env.world.success())
        if truth and self.first_true is None:
            self.first_true = self.t
        for k in self.lengths:
            if self.streak >= k and k not in self.first:
                self.first[k] = (self.t, truth, round(env.task.object_speed(0), 3))
        return False


def claim_lengths(run, env, episodes: int, lengths: list[int]) -> list[tuple]:
    probe = ClaimProbe(env.success_detector, lengths)
    env.success_detector = probe
    rows = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=20000 + ep)  # resets the probe too
        while env.agents:
            a_c, a_d = run.policy.act(obs["arm"], obs["gripper"], greedy_gripper=True)
            obs, _, _, _, _ = env.step({"arm": a_c, "gripper": a_d})
        rows.append((ep, probe.first_true, dict(probe.first)))
    print("(episode, first step of a true success, {claim length: (step, true then, ball speed m/s)}):")
    for r in rows:
        if r[1] is not None or r[2]:
            print("  ", r)
    for k in lengths:
        claims = [r[2][k] for r in rows if k in r[2]]
        true = sum(c[1] for c in claims)
        print(f"claim length {k}: {len(claims)} claims, {true} true at the claim, {len(claims) - true} false")
    print(f"episodes with a true success at some step: {sum(r[1] is not None for r in rows)} of {episodes}")
    return rows


def claim_rates(run_dir: Path) -> list[dict]:
    """The run's claim reviews (--review-rate): per retrain, the claims labelled since the previous one and
    the share of them that were false; and the share after the first retrain (the issue's target: <= 5 %)."""
    records = [r for r in read_jsonl(run_dir / "metrics.jsonl") if r["kind"] == "classifier"]
    if not records:
        return records
    print("retrain, env step, claims labelled (total), false claims (total), false share of the new labels:")
    for r in records:
        print(
            f"  {r['retrain']}, {r['step']}, {r['claims_labelled']}, {r['false_claims']}, "
            f"{r['false_claim_share_new']:.2f}"
        )
    first = records[0]
    later_labels = records[-1]["claims_labelled"] - first["claims_labelled"]
    later_false = records[-1]["false_claims"] - first["false_claims"]
    if later_labels:
        print(
            f"after the first retrain: {later_false} of {later_labels} labelled claims false "
            f"({later_false / later_labels:.1%})"
        )
    return records


if __name__ == "__main__":
    main()
