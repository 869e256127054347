"""Summarize issue #11's screening runs (tennis, state, 12k steps, seeds 0-2) into one markdown table.

python docs/results/screen_tennis/summarize.py /work/screen > docs/results/screen_tennis/README.md
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

VARIANTS = [  # (folder, method, label, trainer flags)
    ("tennis_base", "hilserl", "HIL-SERL", ""),
    ("tennis_base", "harc", "HARC (paper-literal)", ""),
    (
        "tennis_indep_g0",
        "harc_independent",
        "independent critics, no grasp value",
        "--grasp-value-coef 0 --arm-grasp-value-coef 0",
    ),
    (
        "tennis_arm0_resid",
        "harc",
        "HARC, arm lambda_g 0, residual grasp head",
        "--arm-grasp-value-coef 0 --grasp-head residual",
    ),
    (
        "tennis_indep_g0_joint",
        "harc_independent",
        "path: independent critics, no grasp value, gripper on the joint observation",
        "--grasp-value-coef 0 --arm-grasp-value-coef 0 --gripper-joint-obs",
    ),
    (
        "tennis_harc_g0",
        "harc",
        "path: HARC's joint critic, no grasp value",
        "--grasp-value-coef 0 --arm-grasp-value-coef 0",
    ),
    (
        "tennis_arm0_input",
        "harc",
        "HARC, arm lambda_g 0, a_d as critic input",
        "--arm-grasp-value-coef 0 --critic-gripper-input input",
    ),
    (
        "tennis_arm0_exec_dq",
        "harc",
        "HARC, arm lambda_g 0, arm at executed a_d, gripper every step, greedy collection",
        "--arm-grasp-value-coef 0 --arm-objective executed --gripper-update-every 1 --gripper-collect greedy",
    ),
]


def read(path: Path) -> list[dict]:
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            pass
    return out


def run_row(run: Path) -> dict | None:
    if not (run / "metrics.jsonl").exists():
        return None
    recs = read(run / "metrics.jsonl")
    evals = [r for r in recs if r["kind"] == "eval"]
    eps = [r for r in recs if r["kind"] == "episode"]
    learners = [r for r in recs if r["kind"] == "learner"]
    last = eps[-20:]
    return {
        "step": evals[-1]["step"] if evals else 0,
        "eval": evals[-1]["success_rate"] if evals else float("nan"),
        "finished": (run / "eval.json").exists(),
        "train_success": float(np.mean([e["success"] for e in last])) if last else float("nan"),
        "share": float(np.mean([e["intervention_rate"] for e in last])) if last else float("nan"),
        "bound": learners[-1].get("bound/q_grasp_plus_phi") if learners else None,
        "v0": learners[-1].get("value/demo_start_task") if learners else None,
        "outcomes": {k.split("/")[1]: v for k, v in (evals[-1] if evals else {}).items() if k.startswith("outcome/")},
    }


def main(root: Path) -> None:
    print("# Issue #11 screening: `tennis_ball_pnp_v0`, state, 12k steps, seeds 0-2\n")
    print("Each row: `python benchmarks/compare_hilserl.py --tasks tennis_ball_pnp_v0 --methods METHOD --seeds 3")
    print("--steps 12000 --obs state --jobs 1 --out OUT -- FLAGS` on the revised (issue #10) tasks. Eval: success")
    print("over 20 episodes without interventions at the last evaluation (its step in brackets when unfinished);")
    print("training success and operator share over each run's last 20 training episodes; `Q_grasp+Phi` and")
    print("`V_task(demo s0)` from the last learner record (the probes of issue #11; runs started before they")
    print("existed have none).\n")
    head = ["variant", "flags", "eval per seed", "eval mean +- std", "train success (last 20)", "operator share"]
    print("| " + " | ".join([*head, "Q_grasp+Phi", "V_task(demo s0)"]) + " |")
    print("|---|---|---|---|---|---|---|---|")
    for folder, method, label, flags in VARIANTS:
        rows = [run_row(root / folder / "tennis_ball_pnp_v0" / method / f"s{s}") for s in range(3)]
        rows = [r for r in rows if r is not None]
        if not rows:
            print(f"| {label} | `{flags}` | not run | | | | | |")
            continue
        per_seed = ", ".join(f"{r['eval']:.2f}" + ("" if r["finished"] else f" [{r['step']}]") for r in rows)
        done = [r["eval"] for r in rows if r["finished"]]
        mean = f"{100 * np.mean(done):.0f} +- {100 * np.std(done):.0f} ({len(done)} done)" if done else "-"
        ts = ", ".join(f"{r['train_success']:.2f}" for r in rows)
        sh = ", ".join(f"{r['share']:.2f}" for r in rows)
        bound = ", ".join("-" if r["bound"] is None else f"{r['bound']:+.2f}" for r in rows)
        v0 = ", ".join("-" if r["v0"] is None else f"{r['v0']:.2f}" for r in rows)
        print(f"| {label} | `{flags or '-'}` | {per_seed} | {mean} | {ts} | {sh} | {bound} | {v0} |")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "/work/screen"))
