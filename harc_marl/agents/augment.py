"""DrQ random-shift augmentation (DESIGN §3.4): replicate-pad by `pad`, crop back at a random offset."""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812


def random_shift(images: torch.Tensor, pad: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """Shift each image of a (B, H, W, C) batch by an integer offset in [-pad, pad] per axis."""
    if pad <= 0:
        return images
    b, h, w, _ = images.shape
    x = images.permute(0, 3, 1, 2)
    dtype = x.dtype
    padded = F.pad(x.float() if dtype == torch.uint8 else x, (pad, pad, pad, pad), mode="replicate").to(dtype)
    offsets = torch.randint(0, 2 * pad + 1, (b, 2), generator=generator, device="cpu").to(images.device)
    rows = offsets[:, 0:1] + torch.arange(h, device=images.device)  # (B, H)
    cols = offsets[:, 1:2] + torch.arange(w, device=images.device)  # (B, W)
    batch = torch.arange(b, device=images.device)[:, None, None]
    out = padded.permute(0, 2, 3, 1)[batch, rows[:, :, None], cols[:, None, :]]  # (B, H, W, C)
    return out
