"""Hard negatives from training itself (docs/design.md §6): the success classifier's claims reviewed, the
false ones added to its negatives, the classifier retrained every K reviewed claims in the learner's
process while the run goes on.

A *claim* is a streak of `consecutive` positive frames with the gripper open (one per streak, whether the
robot's grasp reading then confirms it or not: a refused claim is the classifier's mistake too). A share
`rate` of the claims (drawn with the run's seed) is shown to a *confirmer*:
- `TruthConfirmer` (sim): the world's ground truth plays the person, at once;
- `KeyConfirmer` (a real robot): a person presses `y` (a success) or `n` (not one) within `window` env
  steps of the claim; a claim nobody labelled in time is dropped, never guessed.
The labelled frames form the claim pool. Every `every` new labels, the classifier is fine-tuned from its
current weights on its own training frames (`<classifier>.data.npz`, written by
`python -m trainers.train_classifier`) plus the pool, repeated so that it is about a fifth of the mix
(HIL-SERL's guide: negatives aimed at the failure modes); the threshold stays. The reward never takes
the confirmer's word: r_task is the classifier's, as it would be with no person watching.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np

POOL_SHARE = 0.2  # the claim pool's share of a retrain's frames (repeated to reach it)


def data_path(classifier_path: str | Path) -> Path:
    """Where `train_classifier` keeps a classifier's training frames: beside it, `.data.npz`."""
    return Path(classifier_path).with_suffix(".data.npz")


def save_training_frames(classifier_path: str | Path, frames: np.ndarray, labels: np.ndarray) -> Path:
    """The frames and labels a classifier was trained on (uint8 frames, int8 labels, no pickle)."""
    path = data_path(classifier_path)
    np.savez_compressed(path, frames=np.asarray(frames, np.uint8), labels=np.asarray(labels, np.int8))
    return path


def load_training_frames(classifier_path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    path = data_path(classifier_path)
    if not path.exists():
        raise FileNotFoundError(
            f"retraining the classifier needs its training frames {path} (python -m trainers.train_classifier "
            "writes them beside the checkpoint)"
        )
    with np.load(path, allow_pickle=False) as f:
        return f["frames"], f["labels"].astype(np.float32)


class TruthConfirmer:
    """The sim's ground truth plays the person: a claim's label is the world's success test, at once."""

    needs_ground_truth = True

    def claim(self, env, index: int) -> bool:
        return bool(env.world.success())

    def tick(self) -> list[tuple[int, bool]]:
        return []

    def waiting(self) -> set[int]:
        return set()


class KeyConfirmer:
    """A person's verdict on a claim: `y` a success, `n` not one, within `window` env steps of it; each
    key labels the oldest claim still waiting. `press(True | False)` does the same from any UI or a test."""

    needs_ground_truth = False

    def __init__(self, window: int = 30, listen: bool = True):
        self.window = window
        self._pending: list[list] = []  # [claim index, steps left]
        self._verdicts: list[bool] = []
        self._lock = threading.Lock()
        self._listener = None
        if listen:
            from harc_marl.hil.teleop import key_listener

            self._listener = key_listener("--review-by key", self._on_press)

    def _on_press(self, key) -> None:
        char = getattr(key, "char", None)
        if char in ("y", "n"):
            self.press(char == "y")

    def press(self, success: bool) -> None:
        with self._lock:
            self._verdicts.append(bool(success))

    def claim(self, env, index: int) -> None:
        """No label yet: the person's key comes within the window (`tick`)."""
        print(f"claimed success #{index}: press y if it is one, n if not (within {self.window} steps)", flush=True)
        self._pending.append([index, self.window])

    def tick(self) -> list[tuple[int, bool]]:
        """Labels given since the last step (each to the oldest claim still waiting); claims past their
        window are dropped."""
        with self._lock:
            verdicts, self._verdicts = self._verdicts, []
        out = []
        for verdict in verdicts:
            if self._pending:
                out.append((self._pending.pop(0)[0], verdict))
        for p in self._pending:
            p[1] -= 1
        self._pending = [p for p in self._pending if p[1] > 0]
        return out

    def waiting(self) -> set[int]:
        """The claims a key may still label."""
        return {index for index, _ in self._pending}

    def close(self) -> None:
        if self._listener is not None:
            self._listener.stop()


class ClaimReview:
    """The claim pool and the retraining schedule of one run (see the module docstring)."""

    def __init__(self, confirmer, rate: float, every: int, epochs: int = 2, seed: int = 0):
        if not 0.0 < rate <= 1.0:
            raise ValueError(f"review rate must be in (0, 1], got {rate}")
        if every < 1:
            raise ValueError(f"retrain_every must be >= 1, got {every}")
        self.confirmer, self.rate, self.every, self.epochs, self.seed = confirmer, rate, every, epochs, seed
        self.rng = np.random.default_rng(seed)
        self.claims = 0  # every claim seen
        self.shown = 0  # claims shown to the confirmer
        self.frames: list[np.ndarray] = []  # the pool: labelled claim frames (the classifier's input)
        self.labels: list[bool] = []
        self._waiting: dict[int, np.ndarray] = {}  # shown, not labelled yet
        self.retrains = 0
        self._labels_at_retrain = 0
        self._base: tuple[np.ndarray, np.ndarray] | None = None  # the classifier's training frames, once read

    def claim(self, env, frame: np.ndarray) -> None:
        """The classifier claimed a success on `frame` (its preprocessed input)."""
        self.claims += 1
        if self.rng.random() < self.rate:
            self.shown += 1
            frame = np.asarray(frame, np.uint8).copy()
            label = self.confirmer.claim(env, self.claims)
            if label is None:  # a person answers later (a claim still waiting at a checkpoint is dropped)
                self._waiting[self.claims] = frame
            else:
                self.frames.append(frame)
                self.labels.append(label)

    def tick(self) -> None:
        """Collect the confirmer's labels (called every env step)."""
        for index, success in self.confirmer.tick():
            frame = self._waiting.pop(index, None)
            if frame is not None:
                self.frames.append(frame)
                self.labels.append(bool(success))
        # a shown claim waits only while the confirmer may still answer it (its window)
        still = self.confirmer.waiting()
        for index in [i for i in self._waiting if i not in still]:
            del self._waiting[index]

    @property
    def unlabelled(self) -> int:
        """Claims shown that a person may still label."""
        return len(self._waiting)

    @property
    def due(self) -> bool:
        return len(self.labels) - self._labels_at_retrain >= self.every

    def retrain(self, clf, base_path: str | Path) -> dict:
        """Fine-tune `clf` in place on its training frames plus the pool; the record of this retrain."""
        from harc_marl.hil.classifier import train_classifier

        t0 = time.perf_counter()
        if self._base is None:  # read once per run: the file does not change under it
            self._base = load_training_frames(base_path)
        x0, y0 = self._base
        xp, yp = np.stack(self.frames), np.asarray(self.labels, np.float32)
        if xp.shape[1:] != x0.shape[1:]:
            raise ValueError(f"claim frames {xp.shape[1:]} do not match the training frames {x0.shape[1:]}")
        new = slice(self._labels_at_retrain, None)
        before = clf.probability(xp) > clf.threshold
        reps = max(1, int(round(POOL_SHARE * len(y0) / ((1 - POOL_SHARE) * len(yp)))))
        x, y = np.concatenate([x0, np.repeat(xp, reps, 0)]), np.concatenate([y0, np.repeat(yp, reps)])
        clf.net = train_classifier(
            x, y, self.epochs, lr=3e-4, seed=self.seed + 1 + self.retrains, init=clf.net, log=None
        )
        after = clf.probability(xp) > clf.threshold
        base_after = clf.probability(x0) > clf.threshold
        self.retrains += 1
        labels = np.asarray(self.labels)
        record = {
            "retrain": self.retrains,
            "claims": self.claims,
            "claims_shown": self.shown,
            "claims_labelled": len(labels),
            "false_claims": int((~labels).sum()),
            "false_claim_share_new": float((~labels[new]).mean()),  # among the labels since the last retrain
            "pool_accuracy_before": float((before == labels).mean()),
            "pool_accuracy_after": float((after == labels).mean()),
            "training_frames_accuracy_after": float((base_after == (y0 > 0.5)).mean()),
            "frames": len(y),
            "seconds": round(time.perf_counter() - t0, 2),
        }
        self._labels_at_retrain = len(labels)
        return record

    # ------------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict:
        """Plain values and arrays (`checkpoint.to_saveable` makes them weights_only-loadable)."""
        return {
            "claims": self.claims,
            "shown": self.shown,
            "retrains": self.retrains,
            "labels_at_retrain": self._labels_at_retrain,
            "labels": np.asarray(self.labels, bool),
            "frames": np.stack(self.frames) if self.frames else np.zeros((0,), np.uint8),
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict) -> None:
        self.claims, self.shown = int(state["claims"]), int(state["shown"])
        self.retrains, self._labels_at_retrain = int(state["retrains"]), int(state["labels_at_retrain"])
        self.labels = [bool(v) for v in state["labels"]]
        self.frames = list(state["frames"]) if self.labels else []
        self.rng.bit_generator.state = state["rng"]
        self._waiting.clear()
