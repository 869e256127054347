"""Where the task reward comes from (docs/design.md §6): `reward="sim" | "classifier" | "human"`.

`sim` asks the world's ground truth (the simulator, or the sim server's report). `classifier` runs the
learned success classifier (`python -m trainers.train_classifier`) on its scene camera after every step;
success needs `consecutive` (3) positive frames in a row and the gripper commanded open (every task ends
with the object released, and the robot knows its own command: the picture need not tell "held on the
goal" from "just let go"), and (`confirm_window`, the trainers' default 20 steps) the object held by the
gripper's own reading shortly before.
`human` ends the episode with success when a person presses a key (default `s`; pynput, the
`harc-marl[keyboard]` extra). Each gives r_task = 1 and ends the episode exactly as ground truth does.
"""

from __future__ import annotations

import threading

REWARD_SOURCES = ("sim", "classifier", "human")
CLAIM_FRAMES = 10  # positive frames in a row that make a claim (EnvConfig.claim_frames; 3 before config version 7)


class ClassifierSuccess:
    """Success when the classifier's P(success) exceeded its threshold on `consecutive` frames in a row
    while the gripper is commanded open and, with `confirm_window` N > 0, the robot's own state confirms
    it: the gripper's grasp reading (`World.held_reading`: its opening inside an object's band and
    squeezing; what a real gripper reports, no camera) was positive within the last N steps. A picture
    alone can be fooled by the policy (an empty gripper parked on the goal, a ball pushed there): those
    claims are refused and counted (`claims`, `refused`)."""

    def __init__(self, path: str, consecutive: int = CLAIM_FRAMES, confirm_window: int = 0, review=None):
        from harc_marl.hil.classifier import SuccessClassifier  # torch only where a classifier is used

        if consecutive < 1:
            raise ValueError(f"consecutive must be >= 1, got {consecutive}")
        if confirm_window < 0:
            raise ValueError(f"confirm_window must be >= 0, got {confirm_window}")
        self.path, self.consecutive, self.confirm_window = path, consecutive, confirm_window
        self.classifier = SuccessClassifier.load(path)
        self.review = review  # hil/claims.ClaimReview: claims shown to a confirmer, the classifier retrained
        self.last_probability = 0.0
        self.streak = 0
        self.since_held = None  # steps since the grasp reading was last positive (None: not this episode)
        self.claims = self.refused = 0  # the classifier's claims (one per streak), those the robot's state refused

    def check(self, env) -> None:
        """Refuse a classifier made for another task or for a camera the env does not have."""
        clf, name = self.classifier, env.metadata["name"]
        if clf.env_id and clf.env_id != name:
            raise ValueError(f"{self.path}: classifier trained on {clf.env_id}, not {name}")
        if clf.camera not in env.scene_camera_keys:
            raise ValueError(f"{self.path}: classifier reads camera {clf.camera!r}; {name} has {env.scene_camera_keys}")
        if self.review is not None and self.review.confirmer.needs_ground_truth and not env.world.has_ground_truth:
            raise ValueError("the claims' confirmer is the sim's ground truth, which this env does not have")

    def reset(self) -> None:
        self.last_probability, self.streak, self.since_held = 0.0, 0, None

    def read(self, env):
        """This step's reading: whether the frame is positive (P(success) over the threshold, the gripper
        commanded open) and the classifier's input; counts the steps since the grasp reading was positive."""
        clf = self.classifier
        if self.confirm_window:
            held = env.world.held_reading() > 0.0
            self.since_held = 0 if held else (None if self.since_held is None else self.since_held + 1)
        frame, _ = env.world.camera(clf.camera, clf.frame_size).read()
        wrist = env.world.camera("wrist", clf.image_size).read()[0] if clf.wrist else None
        x = clf.preprocess(frame, wrist)
        self.last_probability = float(clf.probability(x))
        return self.last_probability > clf.threshold and not env.gripper_closed, x

    def confirmed(self) -> bool:
        """The robot's own state agrees: something was held within the last `confirm_window` steps."""
        return not self.confirm_window or (self.since_held is not None and self.since_held <= self.confirm_window)

    def __call__(self, env) -> bool:
        if self.review is not None:
            self.review.tick()
        positive, x = self.read(env)
        self.streak = self.streak + 1 if positive else 0
        if self.streak < self.consecutive:
            return False
        if self.streak == self.consecutive:  # a new claim (a refused one stays refused while the streak lasts)
            self.claims += 1
            if self.review is not None:
                self.review.claim(env, x)
        if not self.confirmed():
            if self.streak == self.consecutive:
                self.refused += 1  # nothing was held just before: the picture alone does not count
            return False
        return True


class HumanSuccess:
    """Success when `key` was pressed since the last step (`press()` does the same from any UI or a test)."""

    def __init__(self, key: str = "s", listen: bool = True):
        self.key = key
        self._pressed = threading.Event()
        self._listener = None
        if listen:
            from harc_marl.hil.teleop import key_listener

            self._listener = key_listener("reward='human'", self._on_press)

    def _on_press(self, key) -> None:
        if getattr(key, "char", None) == self.key:
            self.press()

    def press(self) -> None:
        self._pressed.set()

    def reset(self) -> None:
        self._pressed.clear()

    def __call__(self, env) -> bool:
        if self._pressed.is_set():
            self._pressed.clear()
            return True
        return False

    def close(self) -> None:
        if self._listener is not None:
            self._listener.stop()


def make_detector(
    reward: str,
    classifier: str = "",
    human_key: str = "s",
    confirm_window: int = 0,
    claim_frames: int = CLAIM_FRAMES,
    review=None,
):
    """None for ground truth, else the detector of `reward` (`confirm_window`, `claim_frames` (its
    `consecutive`), `review`: `ClassifierSuccess`'s)."""
    if reward not in REWARD_SOURCES:
        raise ValueError(f"reward must be one of {REWARD_SOURCES}, got {reward!r}")
    if reward == "classifier":
        if not classifier:
            raise ValueError("reward='classifier' needs classifier=<path> (python -m trainers.train_classifier)")
        return ClassifierSuccess(classifier, claim_frames, confirm_window=confirm_window, review=review)
    if classifier:
        raise ValueError(f"classifier={classifier!r} is only used with reward='classifier' (got reward={reward!r})")
    if claim_frames != CLAIM_FRAMES:
        raise ValueError(f"claim_frames={claim_frames} counts the classifier's frames: it needs reward='classifier'")
    if review is not None:
        raise ValueError("reviewing claims needs reward='classifier'")
    if reward == "human":
        return HumanSuccess(human_key)
    return None
