"""bfloat16 against float32 on this device, for the two places the library offers bfloat16
(docs/design.md §7): the critics' hidden matmuls (`--critic-matmul bfloat16`) and the conv encoders'
autocast (`bf16_autocast`). Each row times the float32 form and the bfloat16 form alternately in one
process, best of `--repeats`, so the ratio holds on a loaded machine.

    python benchmarks/bf16_kernels.py [--batch 256] [--image-size 64] [--repeats 4] [--device auto]

Rows: torch's bmm of an ensemble layer (8 x (B, 320) @ (320, 256)) in float32 and in bfloat16;
`nets.low_bmm` on the same bfloat16 operands (the native kernel where the CPU has one, else the float32
fallback); the small CNN encoder's forward + backward at (B, S, S, 3) without and with autocast.
Prints one line per row and, last, one JSON line with every figure and `native_bf16_cpu`.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import torch

from harc_marl.agents.base import resolve_device
from harc_marl.agents.nets import NATIVE_BF16_CPU, ImageEncoder, low_bmm


def best_ms(fns: dict[str, Callable[[], object]], repeats: int, device: torch.device) -> dict[str, float]:
    """Each fn's best wall time in ms over `repeats`, the fns interleaved (one warm-up call each)."""
    best = dict.fromkeys(fns, float("inf"))
    for rep in range(repeats + 1):
        for name, fn in fns.items():
            if device.type == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            fn()
            if device.type == "cuda":
                torch.cuda.synchronize()
            if rep:  # the first pass warms up
                best[name] = min(best[name], (time.perf_counter() - t0) * 1000)
    return best


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    ap.add_argument("--batch", type=int, default=256, help="rows per matmul and images per encoder pass")
    ap.add_argument("--image-size", type=int, default=64, help="square image side in pixels")
    ap.add_argument("--repeats", type=int, default=4, help="timed repeats; the best one is printed")
    ap.add_argument("--device", default="cpu", help="cpu, cuda or auto")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the trainer's default: 1)")
    args = ap.parse_args(argv)
    if args.batch < 1 or args.image_size < 16 or args.repeats < 1:
        ap.error("--batch and --repeats must be >= 1 and --image-size >= 16")
    torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(8, args.batch, 320, generator=gen).to(device)
    b = torch.randn(8, 320, 256, generator=gen).to(device)
    al, bl = a.bfloat16(), b.bfloat16()
    mm = best_ms(
        {
            "bmm_float32": lambda: torch.bmm(a, b),
            "bmm_bfloat16": lambda: torch.bmm(al, bl),
            "low_bmm": lambda: low_bmm(al, bl),
        },
        args.repeats,
        device,
    )
    torch.manual_seed(0)
    encs = {bf: ImageEncoder(args.image_size, "small_cnn", 256, "layer", bf16=bf).to(device) for bf in (False, True)}
    img = torch.randint(0, 256, (args.batch, args.image_size, args.image_size, 3), dtype=torch.uint8, device=device)
    conv = best_ms(
        {
            "conv_float32": lambda: encs[False](img).sum().backward(),
            "conv_autocast": lambda: encs[True](img).sum().backward(),
        },
        args.repeats,
        device,
    )
    out = {**mm, **conv}
    print(f"device {device}, native bfloat16 CPU kernel: {NATIVE_BF16_CPU}, batch {args.batch}")
    print(f"ensemble bmm 8 x ({args.batch}, 320) @ (320, 256), ms:")
    for k in ("bmm_float32", "bmm_bfloat16", "low_bmm"):
        print(f"  {k:14s} {out[k]:9.2f}   {out[k] / out['bmm_float32']:6.2f}x float32")
    print(f"small CNN encoder forward + backward at ({args.batch}, {args.image_size}, {args.image_size}, 3), ms:")
    for k in ("conv_float32", "conv_autocast"):
        print(f"  {k:14s} {out[k]:9.2f}   {out[k] / out['conv_float32']:6.2f}x float32")
    record = {"device": str(device), "native_bf16_cpu": NATIVE_BF16_CPU, "batch": args.batch, **out}
    print(json.dumps(record))
    return record


if __name__ == "__main__":
    main()
