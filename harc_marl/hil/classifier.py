"""The learned success classifier (docs/design.md §6): a small CNN on one scene camera, P(success | frame).

On a real robot nothing tells the env that the task succeeded; this network, trained on scene frames
labelled while demonstrations were recorded (in the sim: by ground truth), does. Its checkpoint holds
weights and plain settings only, so it loads with `torch.load(..., weights_only=True)`.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch
from torch import nn

from harc_marl.agents.nets import SmallCNN, SpatialEmbedding
from harc_marl.data import checkpoint

FORMAT = "harc-success-classifier"


class SuccessNet(nn.Module):
    """SmallCNN -> spatial softmax-free embedding -> MLP -> one logit; input uint8 (B, H, W, C): C = 3 for
    one camera, 6 for the scene crop with the wrist camera beside it in the channels."""

    def __init__(self, image_size: int, hidden: int = 64, in_channels: int = 3):
        super().__init__()
        self.cnn = SmallCNN(in_channels=in_channels)
        with torch.no_grad():
            h = self.cnn(torch.zeros(1, in_channels, image_size, image_size)).shape[-1]
        self.pool = SpatialEmbedding(self.cnn.out_channels, h, h)
        self.head = nn.Sequential(nn.Linear(self.cnn.out_channels * 8, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, img: torch.Tensor) -> torch.Tensor:
        x = img.permute(0, 3, 1, 2).float().div(255.0)
        return self.head(self.pool(self.cnn(x))).squeeze(-1)


class SuccessClassifier:
    """A trained `SuccessNet` with its camera, decision threshold and input window: the camera's
    `frame_size` px frame, cropped to `crop` (x, y, width, height; None: whole frame), resized to `image_size`
    (the goal region only, so an arm pose elsewhere in the picture cannot look like success); with `wrist`,
    the wrist camera's frame (resized to `image_size`) joins it as three more channels (the task's both
    cameras: the scene shows where the object is, the wrist whether the gripper still holds it)."""

    def __init__(
        self,
        net: SuccessNet,
        camera: str,
        image_size: int,
        threshold: float = 0.5,
        env_id: str = "",
        frame_size: int | None = None,
        crop: tuple[int, int, int, int] | None = None,
        wrist: bool = False,
    ):
        if not 0.0 < threshold < 1.0:
            raise ValueError(f"classifier threshold must be in (0, 1), got {threshold}")
        self.net, self.camera, self.env_id = net, str(camera), str(env_id)
        self.image_size, self.threshold = int(image_size), float(threshold)  # plain types: weights_only loads them
        self.frame_size = int(frame_size or image_size)
        self.wrist, self.channels = bool(wrist), 6 if wrist else 3
        self.crop = None if crop is None else tuple(int(v) for v in crop)
        if self.crop is not None:
            x, y, w, h = self.crop
            if min(x, y) < 0 or w < 1 or h < 1 or x + w > self.frame_size or y + h > self.frame_size:
                raise ValueError(f"classifier crop {self.crop} is not inside a {self.frame_size} px frame")
        self.net.eval()

    def preprocess(self, frame: np.ndarray, wrist_frame: np.ndarray | None = None) -> np.ndarray:
        """A camera frame (frame_size, frame_size, 3) and, with `wrist`, the wrist camera's -> the network's
        input (image_size, image_size, 3 or 6)."""
        frame = np.asarray(frame)
        if frame.shape != (self.frame_size, self.frame_size, 3):
            raise ValueError(f"classifier reads ({self.frame_size}, {self.frame_size}, 3) frames, got {frame.shape}")
        x = window(frame, self.crop, self.image_size)
        if not self.wrist:
            return x
        if wrist_frame is None:
            raise ValueError("this classifier reads the wrist camera too: pass its frame")
        return np.concatenate([x, window(np.asarray(wrist_frame), None, self.image_size)], axis=-1)

    @torch.no_grad()
    def probability(self, frames: np.ndarray) -> np.ndarray:
        """P(success) of frames (H, W, 3) or (B, H, W, 3) uint8."""
        x = torch.as_tensor(np.asarray(frames))
        single = x.dim() == 3
        if single:
            x = x[None]
        if tuple(x.shape[1:]) != (self.image_size, self.image_size, self.channels):
            raise ValueError(
                f"classifier expects ({self.image_size}, {self.image_size}, {self.channels}) frames, "
                f"got {tuple(x.shape[1:])}"
            )
        p = torch.sigmoid(self.net(x)).numpy()
        return p[0] if single else p

    def __call__(self, frame: np.ndarray) -> bool:
        """Is this camera frame a success?"""
        return bool(self.probability(self.preprocess(frame)) > self.threshold)

    def save(self, path) -> None:
        checkpoint.save(
            path,
            {
                "format": FORMAT,
                "state_dict": self.net.state_dict(),
                "camera": self.camera,
                "image_size": self.image_size,
                "threshold": float(self.threshold),
                "env_id": self.env_id,
                "frame_size": self.frame_size,
                "crop": None if self.crop is None else list(self.crop),
                "wrist": self.wrist,
            },
        )

    @classmethod
    def load(cls, path) -> SuccessClassifier:
        payload = checkpoint.load(path)
        if payload.get("format") != FORMAT:
            raise ValueError(f"{path}: not a success classifier (format {payload.get('format')!r})")
        wrist = bool(payload.get("wrist", False))  # classifiers saved before the option read one camera
        net = SuccessNet(int(payload["image_size"]), in_channels=6 if wrist else 3)
        net.load_state_dict(payload["state_dict"])
        crop = payload.get("crop")
        return cls(
            net,
            payload["camera"],
            int(payload["image_size"]),
            float(payload["threshold"]),
            payload["env_id"],
            frame_size=payload.get("frame_size"),
            crop=None if crop is None else tuple(crop),
            wrist=wrist,
        )


def window(frame: np.ndarray, crop: tuple[int, int, int, int] | None, image_size: int) -> np.ndarray:
    """`frame` cropped to (x, y, width, height) (None: all of it), resized to image_size x image_size."""
    if crop is not None:
        x, y, w, h = crop
        frame = frame[y : y + h, x : x + w]
    if frame.shape[:2] != (image_size, image_size):
        frame = cv2.resize(frame, (image_size, image_size), interpolation=cv2.INTER_AREA)
    return frame


def train_classifier(
    frames: np.ndarray,
    labels: np.ndarray,
    epochs: int = 8,
    batch_size: int = 128,
    lr: float = 1e-3,
    seed: int = 0,
    log=print,
    init: SuccessNet | None = None,
) -> SuccessNet:
    """Fit a `SuccessNet` with a class-balanced BCE loss (successes are the rarer frames) and random shifts;
    from a copy of `init`'s weights when given (the claim review's fine-tuning, `hil/claims.py`). The
    caller's torch random stream is left as it was (a training run's own draws do not move)."""
    with torch.random.fork_rng():
        return _fit(frames, labels, epochs, batch_size, lr, seed, log, init)


def _fit(frames, labels, epochs, batch_size, lr, seed, log, init) -> SuccessNet:
    import copy

    from harc_marl.agents.augment import random_shift

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = copy.deepcopy(init).train() if init is not None else SuccessNet(frames.shape[1], in_channels=frames.shape[-1])
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    pos = max(1, int(labels.sum()))
    pos_weight = torch.tensor((len(labels) - pos) / pos)
    loss_fn = nn.BCEWithLogitsLoss(pos_weight=pos_weight)
    x_all, y_all = torch.as_tensor(frames), torch.as_tensor(labels, dtype=torch.float32)
    for epoch in range(epochs):
        order = rng.permutation(len(labels))
        total = 0.0
        for i in range(0, len(order), batch_size):
            idx = torch.as_tensor(order[i : i + batch_size])
            x = random_shift(x_all[idx], pad=2)
            loss = loss_fn(net(x), y_all[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        if log is not None:
            log(f"epoch {epoch + 1}/{epochs}: loss {total / len(labels):.4f}")
    net.eval()
    return net
