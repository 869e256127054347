"""The arm critic's task value (min over its members) on 2048 transitions of a run's own demo and policy
buffers: at the data's action, the actor's mean, sign(mean), 2 x mean clipped, uniform random actions
(mean, and max of 16), with the share of states where it exceeds 1 (the largest return), the actor's
|mean| and std, and |dQ/da| at the mean.

    python docs/results/screen_pipeline/ivpen_check/tools/arm_q_probe.py RUN_DIR:STEP [RUN_DIR:STEP ...]
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch

from harc_marl.agents.base import to_torch
from harc_marl.data.replay import ReplayBuffer
from harc_marl.runtime.trainer import load_run


def probe_part(core, buf: ReplayBuffer) -> dict:
    b = to_torch(buf.sample(2048, np.random.default_rng(0)), "cpu")
    crit = core.critics["arm"]
    with torch.no_grad():
        f = core.features(b["obs"])

        def q(a):  # the task head, min over the members (B,)
            return crit(f.z, a)[0, :, :, 0].min(0).values

        mean, log_std = core.arm_actor.distribution(f.arm)
        mu = torch.tanh(mean)
        qs = {"data": q(b["a_c"]), "mu": q(mu), "sat": q(torch.sign(mu)), "2mu_clip": q((2 * mu).clamp(-1, 1))}
        rand = torch.stack([q(torch.rand_like(mu) * 2 - 1) for _ in range(16)])
        r = {k: round(float(v.mean()), 3) for k, v in qs.items()}
        r["rand_mean"], r["rand_max"] = round(float(rand.mean()), 3), round(float(rand.max(0).values.mean()), 3)
        r["frac_mu_gt1"] = round(float((qs["mu"] > 1).float().mean()), 3)
        r["abs_mu"], r["frac_sat"] = round(float(mu.abs().mean()), 3), round(float((mu.abs() > 0.95).float().mean()), 3)
        r["abs_a_data"], r["std"] = round(float(b["a_c"].abs().mean()), 3), round(float(log_std.exp().mean()), 3)
        r["intervened"] = round(float(b["intervened"].mean()), 3)
    a = mu.clone().requires_grad_(True)
    grad = torch.autograd.grad(crit(f.z, a)[0, :, :, 0].min(0).values.sum(), a)[0]
    r["dq_da_norm"] = round(float(grad.norm(dim=-1).mean()), 3)
    return r


def main(args: list[str]) -> None:
    for arg in args:
        run_dir, step = arg.rsplit(":", 1)
        core = load_run(run_dir).core.eval()
        out = {"run": run_dir, "step": int(step)}
        for part in ("demo", "policy"):
            out[part] = probe_part(core, ReplayBuffer.load(Path(run_dir) / f"{part}_buffer_{int(step):09d}.npz"))
        print(json.dumps(out))


if __name__ == "__main__":
    torch.set_num_threads(1)
    main(sys.argv[1:])
