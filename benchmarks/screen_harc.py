"""Screen HARC's open choices (DESIGN §3.3) beside HIL-SERL: named variants x tasks x seeds, one table.

    python benchmarks/screen_harc.py --variants all --seeds 3 --steps 12000 --jobs 2 --out runs/screen
    python benchmarks/screen_harc.py --summary-only --out runs/screen      # the table of what has run
    python benchmarks/screen_harc.py --out runs/screen_pot --tasks pot_reset_v0 --contrast p_gpen,p_default
                                                                            # a pre-registered reading, A vs B

A variant is one or more methods with trainer flags (the table VARIANTS below; the flags are HARC's
choices, so a variant's HIL-SERL runs without them); `base` is HIL-SERL and
paper-literal HARC, the `path_*` variants walk from HIL-SERL to HARC one piece at a time. All runs of
all variants share one pool of `--jobs` processes (one torch thread each), the same env, operator and
demonstrations per (task, seed), and resume: finished runs are skipped, interrupted ones continue.
Layout: <out>/<variant>/<task>/<method>/s<seed>; the table goes to <out>/README.md and results.json:
eval success at the last evaluation per seed (mean +- std over finished seeds), training success and
operator share over the last 20 training episodes, the probes `bound/q_grasp_plus_phi` and
`value/demo_start_task` of the last learner record, and the outcome counts of the last evaluation; below
it the learner's diagnostics (docs/design.md §5) per run, averaged over its last 5k env steps.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from pathlib import Path
from typing import NamedTuple

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from harc_marl.agents.methods import METHOD_TABLE  # noqa: E402
from harc_marl.cli import HelpFormatter  # noqa: E402
from harc_marl.runtime.metrics import read_jsonl  # noqa: E402
from trainers.common import (  # noqa: E402
    build_parser,
    check_settings,
    config_from_args,
    env_kwargs,
    record_demos,
    run_config,
    train_all,
)


class Variant(NamedTuple):
    methods: tuple[str, ...]
    flags: tuple[str, ...]
    label: str
    shared: bool = False  # the flags are the shared pipeline's: every method of the variant runs with them
    folders: tuple[str, ...] = ()  # the runs' folder per method, where it is not the method's name

    def folder(self, method: str) -> str:
        return self.folders[self.methods.index(method)] if self.folders else method


NO_GRASP_VALUE = ("--grasp-value-coef", "0", "--arm-grasp-value-coef", "0")
PAPER_LAMBDA = ("--grasp-value-coef", "1", "--arm-grasp-value-coef", "1")
REPAIR20 = ("--loss-patience", "20")  # the operator's 20-step repair delay (banana's default since 8ffcd06)
E4B = ("--ensemble-size", "4", "--target-subset", "2", "--critic-matmul", "bfloat16")  # 4 bfloat16 critics, min of 2
E4B_DL100 = (*E4B, "--deadline", "100")  # with block's operator default from the screening, written out
# The screening of issue #11 ran before HARC's defaults were chosen: its joint-critic runs (today's
# `harc_joint`) sit in folders named `harc`, its per-agent runs (today's `harc`) in `harc_independent`;
# every flag is spelled out so the runs stay the same.
J, A = ("harc",), ("harc_independent",)  # their folders
NOW_DEFAULT = ("p_ens4",)  # variants whose flags a later default adopted (config version 9): each reruns as p_default
VARIANTS: dict[str, Variant] = {
    "base": Variant(
        ("hilserl", "harc_joint"), PAPER_LAMBDA, "HIL-SERL; HARC paper-literal", folders=("hilserl", "harc")
    ),
    # the path from HIL-SERL to HARC, one piece at a time (issue #11)
    "path_joint_obs": Variant(
        ("harc",), (*NO_GRASP_VALUE, "--gripper-joint-obs"), "SAC gripper on the joint obs, own critics", folders=A
    ),
    "indep_g0": Variant(("harc",), NO_GRASP_VALUE, "SAC gripper on its own obs, own critics", folders=A),
    "harc_g0": Variant(
        ("harc_joint",), NO_GRASP_VALUE, "HARC's joint critic, no grasp value in either actor", folders=J
    ),
    # single changes to HARC
    "arm0_resid": Variant(
        ("harc_joint",),
        ("--grasp-value-coef", "1", "--arm-grasp-value-coef", "0", "--joint", "grasp_head=residual"),
        "arm lambda_g 0, residual grasp head",
        folders=J,
    ),
    "arm0_input": Variant(
        ("harc_joint",),
        ("--grasp-value-coef", "1", "--arm-grasp-value-coef", "0", "--joint", "critic_gripper_input=input"),
        "arm lambda_g 0, a_d as input",
        folders=J,
    ),
    "arm0_exec_dq": Variant(
        ("harc_joint",),
        (
            *("--grasp-value-coef", "1", "--arm-grasp-value-coef", "0", "--joint", "arm_objective=executed"),
            *("--gripper-update-every", "1", "--gripper-collect", "greedy"),
        ),
        "arm lambda_g 0, arm at the executed a_d, gripper every critic step and greedy",
        folders=J,
    ),
    "critic_greedy": Variant(
        ("harc_joint",),
        (*PAPER_LAMBDA, "--joint", "next_gripper_value=critic_greedy"),
        "V(s') at the greedy a_d",
        folders=J,
    ),
    "indep_arm0": Variant(
        ("harc",),
        ("--grasp-value-coef", "1", "--arm-grasp-value-coef", "0"),
        "own critics, grasp value in the gripper's objective only",
        folders=A,
    ),
    "hilserl": Variant(("hilserl",), (), "the baseline alone (other tasks)"),
    # fixes for the joint critic, from harc_g0 (the step of the path where success drops)
    "g0_exec": Variant(
        ("harc_joint",),
        (*NO_GRASP_VALUE, "--joint", "arm_objective=executed"),
        "harc_g0 with the arm at the executed a_d",
        folders=J,
    ),
    "g0_input": Variant(
        ("harc_joint",),
        (*NO_GRASP_VALUE, "--joint", "critic_gripper_input=input"),
        "harc_g0 with a_d as a critic input",
        folders=J,
    ),
    "g0_cgreedy": Variant(
        ("harc_joint",),
        (*NO_GRASP_VALUE, "--joint", "next_gripper_value=critic_greedy"),
        "harc_g0 with V(s') at the greedy a_d",
        folders=J,
    ),
    # the shared pipeline's open choices (issue 22, DESIGN §3.6), one change at a time from today's default.
    # A variant's flags are relative to the code's defaults where it runs (each run's config.json keeps what
    # it ran with): since config version 9 the default critics are E 4 with the min of 2, so e.g. `p_r20_bf16`
    # rerun now has four critics; `p_v8` writes the earlier default out, and `NOW_DEFAULT` names the variants
    # whose every flag is now a default.
    "p_default": Variant(("harc",), (), "today's pipeline", shared=True),
    "p_v8": Variant(
        ("harc",),
        ("--ensemble-size", "2", "--target-subset", "0"),
        "the default critics before config version 9 (E 2, min of all)",
        True,
    ),
    "p_hilserl": Variant(("hilserl",), (), "HIL-SERL on today's pipeline", shared=True),
    "p_ens10": Variant(
        ("harc",), ("--ensemble-size", "10", "--target-subset", "2"), "10 critics, min of 2 (REDQ)", True
    ),
    "p_ens4": Variant(("harc",), ("--ensemble-size", "4", "--target-subset", "2"), "4 critics, min of 2 (REDQ)", True),
    "p_utd4": Variant(
        ("harc",), ("--utd", "4", "--actor-update-every", "8"), "UTD 4, actors as often as at UTD 2", True
    ),
    "p_layernorm": Variant(("harc",), ("--critic-norm", "layer"), "LayerNorm in the critics", True),
    "p_trunk": Variant(
        ("harc",), ("--critic-trunk", "shared"), "both heads of a critic on one trunk (the paper)", True
    ),
    "p_floor": Variant(
        ("harc",), ("--success-floor", "0.5", "--floor-patience", "5"), "operator: patience 5 below 50 % success", True
    ),
    "p_deadline": Variant(("harc",), ("--deadline", "100"), "operator: finishes the last 100 steps", True),
    "p_pat5": Variant(  # from operator_success.py --run on p_deadline's block policy at 30k (0.62 -> 0.88)
        ("harc",), ("--patience", "5"), "operator: takes over after 5 steps without progress", True
    ),
    "p_floor80": Variant(  # p_pat5 only while needed: patience 5 takes 40 % of the expert's own steps on block
        ("harc",),
        ("--success-floor", "0.8", "--floor-patience", "5"),
        "operator: patience 5 while fewer than 80 % of the last 20 episodes succeeded",
        True,
    ),
    "p_guard": Variant(
        ("harc",), ("--guard-release",), "operator: keeps the gripper closed off the goal (failure_modes.py)", True
    ),
    "p_repair20": Variant(
        ("harc",), REPAIR20, "operator: waits 20 steps below the stage reached before repairing", True
    ),
    "p_hilserl_repair20": Variant(("hilserl",), REPAIR20, "HIL-SERL with the operator of p_repair20", shared=True),
    "p_ivpen": Variant(  # RLIF (Luo et al. 2024): an intervention is a negative reward; release_costs.py
        ("harc",), ("--intervention-penalty", "0.5"), "r_task - 0.5 on the policy's step before a takeover", True
    ),
    # the grasp head in the gripper's objective (issue 23 item 4, the paper's HRA): HARC's choice, HIL-SERL has none
    "p_gval03": Variant(("harc",), ("--grasp-value-coef", "0.3"), "the gripper weighs its grasp head, lambda_g 0.3"),
    "p_gval1": Variant(("harc",), ("--grasp-value-coef", "1"), "the gripper weighs its grasp head, lambda_g 1"),
    # the best combination (issue 22 item 3): the two single changes that read best on banana seed 0
    "p_repair20_gval03": Variant(
        ("harc",),
        (*REPAIR20, "--grasp-value-coef", "0.3"),
        "p_repair20 and p_gval03 together (lambda_g 0.3 is HARC's; HIL-SERL's form is p_repair20)",
    ),
    # one change at a time from the new default on banana (its repair delay 20, p_repair20's setting, is the
    # task's default since 8ffcd06; written out so that the runs mean the same at any commit)
    "p_r20_trunk": Variant(
        ("harc",), (*REPAIR20, "--critic-trunk", "shared"), "p_repair20 + both heads on one trunk", True
    ),
    "p_r20_ens4": Variant(
        ("harc",),
        (*REPAIR20, "--ensemble-size", "4", "--target-subset", "2"),
        "p_repair20 + 4 critics, min of 2 (REDQ)",
        True,
    ),
    "p_r20_utd4": Variant(
        ("harc",),
        (*REPAIR20, "--utd", "4", "--actor-update-every", "8"),
        "p_repair20 + UTD 4, actors as often as at UTD 2",
        True,
    ),
    "p_r20_bf16": Variant(  # a precision change, not the same math: screened like any other change
        ("harc",),
        (*REPAIR20, "--critic-matmul", "bfloat16"),
        "p_repair20 + the critics' hidden matmuls in bfloat16 (1.5-1.7x the learner here)",
        True,
    ),
    "p_r20_ens4_bf16": Variant(  # the combination, if both single changes hold on three seeds
        ("harc",),
        (*REPAIR20, *E4B),
        "p_r20_ens4 with the critics' hidden matmuls in bfloat16",
        True,
    ),
    "p_r20_floor": Variant(
        ("harc",),
        (*REPAIR20, "--success-floor", "0.5", "--floor-patience", "5"),
        "p_repair20 + operator patience 5 below 50 % success",
        True,
    ),
    # behaviour cloning on the expert's rows for the arm (TD3+BC, ConRFT): block's arm critic is flat in a_c
    # at the start states (docs/design.md §3.6), so the arm drives away from the cube below it
    "p_bc01": Variant(("harc",), ("--arm-bc-coef", "0.1"), "the arm's loss + 0.1 x its gap to the expert's a_c", True),
    "p_r20_bc01": Variant(
        ("harc",), (*REPAIR20, "--arm-bc-coef", "0.1"), "p_repair20 + the arm's BC term, beta 0.1", True
    ),
    # the candidate default (p_r20_ens4_bf16 without the repair delay written out: 20 is banana's task default,
    # block keeps its 3) and the BC term on it, for block
    "p_e4b": Variant(
        ("harc",),
        E4B,
        "4 critics, min of 2, bfloat16 matmuls (the candidate default)",
        True,
    ),
    "p_e4b_bc01": Variant(
        ("harc",),
        (*E4B, "--arm-bc-coef", "0.1"),
        "p_e4b + the arm's BC term, beta 0.1",
        True,
    ),
    # block with its operator default from the screening (the deadline: docs/results/screen_pipeline), written out
    "p_e4b_dl100": Variant(
        ("harc",),
        E4B_DL100,
        "p_e4b with the operator finishing the last 100 steps (block's)",
        True,
    ),
    "p_e4b_dl100_bc01": Variant(
        ("harc",),
        (*E4B_DL100, "--arm-bc-coef", "0.1"),
        "p_e4b_dl100 + the arm's BC term, beta 0.1",
        True,
    ),
    # block's operator: its deadline 150 (take over from step 51) while fewer than 90 % of the last 20 episodes
    # succeeded, its 100 once they do (issue 22: assisted training success >= 0.80 through a run), beside the
    # control p_e4b_dl100 (docs/results/screen_pipeline/README.md, the rule written before the run)
    "p_e4b_fdl150": Variant(
        ("harc",),
        (*E4B_DL100, "--success-floor", "0.9", "--floor-deadline", "150"),
        "p_e4b_dl100 with the deadline 150 below 90 % success",
        True,
    ),
    # the switch penalty in the gripper critic's task head (docs/design.md §3.3): at lambda_g 0 HARC's gripper
    # otherwise never pays for a flip, where HIL-SERL's grasp DQN does (pot's final runs: HARC opens off the goal)
    "p_gpen": Variant(("harc",), ("--gripper-switch-penalty", "task"), "the switch penalty in the gripper's task head"),
    # the gripper actor every critic step (4x the default's updates): at pot's releases the actor lags its
    # critic, and more steps against a frozen critic close most of the gap (benchmarks/gripper_lag.py,
    # docs/results/screen_pot/README.md)
    "p_gup1": Variant(("harc",), ("--gripper-update-every", "1"), "the gripper actor every critic step"),
    # the default's grasp head steers neither actor (lambda_g 0): it only trains the shared encoder (issue 23)
    "p_nograsp": Variant(("harc_no_grasp",), (), "the task head alone (no grasp head, r_grasp unused)"),
    # joint-critic forms against the partner mechanism (issue 23, docs/design.md §3.3): the paper's form
    # (joint critic, lambda_g 1 in both actors) with one change each, then all of them
    "j_paper": Variant(("harc_joint",), PAPER_LAMBDA, "the paper's joint critic, lambda_g 1"),
    "j_data": Variant(
        ("harc_joint",), (*PAPER_LAMBDA, "--joint", "next_gripper_value=data"), "targets at the data's next a_d"
    ),
    "j_pgreedy": Variant(
        ("harc_joint",), (*PAPER_LAMBDA, "--joint", "next_gripper_value=policy_greedy"), "targets at greedy p'"
    ),
    "j_gexec": Variant(
        ("harc_joint",), (*PAPER_LAMBDA, "--joint", "gripper_objective=executed"), "gripper at the executed a_c"
    ),
    "j_noent": Variant(
        ("harc_joint",), (*PAPER_LAMBDA, "--joint", "gripper_entropy_backup=false"), "no alpha_d H(p') in the target"
    ),
    "j_trunk": Variant(("harc_joint",), (*PAPER_LAMBDA, "--critic-trunk", "shared"), "heads on one trunk"),
    "j_all": Variant(
        ("harc_joint",),
        (
            *PAPER_LAMBDA,
            *("--joint", "next_gripper_value=data", "--joint", "gripper_objective=executed"),
            *("--joint", "gripper_entropy_backup=false"),
        ),
        "data's next a_d, executed a_c, no gripper entropy",
    ),
    # from the seven forms' diagnostics on seed 0 (docs/results/screen_tennis/README.md): the grasp head breaks
    # its bound -Phi(s) in six of them, and steers the arm harder than the task head. The two ideas apart: the
    # joint critic with the grasp value in no objective, and in the gripper's only
    "j_g0": Variant(("harc_joint",), (), "the joint critic at its defaults: lambda_g 0 in both actors"),
    "j_arm0": Variant(
        ("harc_joint",),
        ("--grasp-value-coef", "1", "--arm-grasp-value-coef", "0"),
        "the joint critic, lambda_g 1 in the gripper's objective only",
    ),
    # the paper's HRA claim in its own conditions (issue 23 item 4a): sensor noise on every proprio and
    # privileged-state entry (as docs/results/final/noise), the grasp head's weight in the gripper's objective
    **{
        f"n{level}_g{tag}": Variant(
            ("harc",),
            ("--proprio-noise-std", f"0.0{level}", "--state-noise-std", f"0.0{level}", "--grasp-value-coef", coef),
            f"sensor noise 0.0{level}, the gripper's lambda_g {coef}",
            True,
        )
        for level in (1, 3)
        for tag, coef in (("0", "0"), ("03", "0.3"), ("1", "1"))
    },
}


# the learner's diagnostics of the critic-actor coupling (docs/design.md §5), tabled per run as the mean over the
# learner records of its last DIAGNOSTICS_WINDOW env steps
DIAGNOSTICS = (
    ("diag/grasp_task_grad_ratio", "grasp/task action-gradient on a_c"),
    ("diag/flip_prob", "gripper flip prob"),
    ("diag/flip_rate_data", "flip rate (data)"),
    ("diag/gripper_agree", "gripper's argmax = its critic's"),
    ("diag/gripper_entropy_in_target", "gamma alpha_d H(p') in the arm's target"),
    ("diag/partner_swap", "partner-swap gap"),
    ("value/grasp_advantage", "Q(close)-Q(stay) at demo grasps"),
    ("value/grasp_advantage_sign_kept", "its sign kept"),
    ("entropy/arm", "arm entropy"),
    ("entropy/gripper", "gripper entropy"),
    ("alpha_d", "alpha_d"),
)
DIAGNOSTICS_WINDOW = 5000


def diagnostics(learner: list[dict], window: int = DIAGNOSTICS_WINDOW) -> dict:
    """Each diagnostic's mean over the learner records of the last `window` env steps (absent: never logged)."""
    if not learner:
        return {}
    recent = [r for r in learner if r["step"] > learner[-1]["step"] - window]
    out = {}
    for key, _ in DIAGNOSTICS:
        values = [r[key] for r in recent if r.get(key) is not None]
        if values:
            out[key] = float(np.mean(values))
    return out


def run_summary(run: Path) -> dict | None:
    """What one run directory says so far (None before it has logged anything)."""
    if not (run / "metrics.jsonl").exists():
        return None
    recs = read_jsonl(run / "metrics.jsonl")
    evals = [r for r in recs if r["kind"] == "eval"]
    episodes = [r for r in recs if r["kind"] == "episode"]
    last = episodes[-20:]
    learners = [r for r in recs if r["kind"] == "learner"]
    learner = (learners or [{}])[-1]
    final = evals[-1] if evals else {}
    return {
        "step": final.get("step", 0),
        "minutes": final["elapsed_s"] / 60 if "elapsed_s" in final else None,
        "updates_per_s": learner.get("updates_per_s"),
        "eval": final.get("success_rate"),
        "eval_episodes": final.get("eval_episodes"),
        "curve": [r.get("success_rate") for r in evals],  # every evaluation, arm sampled
        # the mean of the last two evaluations: one evaluation swings by up to 0.45 from the one 5k before
        "last_two": float(np.mean([r["success_rate"] for r in evals[-2:]])) if len(evals) >= 2 else None,
        "finished": (run / "eval.json").exists(),
        "train_success": float(np.mean([e["success"] for e in last])) if last else None,
        # operator-assisted training success of the episodes ending in each 5k window (block's test: >= 0.8)
        "train_windows": window_means(episodes, "success"),
        "operator_share": float(np.mean([e["intervention_rate"] for e in last])) if last else None,
        "q_grasp_plus_phi": learner.get("bound/q_grasp_plus_phi"),
        "demo_start_value": learner.get("value/demo_start_task"),
        "outcomes": {k.split("/", 1)[1]: v for k, v in final.items() if k.startswith("outcome/")},
        "failures": {k.split("/", 1)[1]: v for k, v in final.items() if k.startswith("failure/") and v},
        "diagnostics": diagnostics(learners),
    }


def window_means(episodes: list[dict], key: str, window: int = 5000) -> list[float | None]:
    """The mean of `key` over the episodes ending in each `window` env steps (None: no episode ended there)."""
    if not episodes:
        return []
    sums = np.zeros(int(max(e["step"] - 1 for e in episodes)) // window + 1)
    counts = np.zeros_like(sums)
    for e in episodes:
        sums[(e["step"] - 1) // window] += e[key]
        counts[(e["step"] - 1) // window] += 1
    return [float(t / n) if n else None for t, n in zip(sums, counts, strict=True)]


def _windows(values: list) -> str:
    return "/".join("-" if x is None else f"{x:.2f}".lstrip("0") for x in values)


def _fmt(values: list, spec: str = ".2f") -> str:
    return ", ".join("-" if v is None else format(v, spec) for v in values)


def table(out: Path, variants: list[str], tasks: list[str], seeds: list[int]) -> tuple[str, dict]:
    """The markdown table of every (variant, method, task) and the numbers behind it."""
    head = ["variant", "method", "task", "eval per seed", "eval mean +- std", "last two evals mean +- std"]
    head += ["evals per seed (every eval)", "env steps", "minutes"]
    head += ["learner it/s", "train success (last 20)", "train success per 5k (assisted)"]
    head += ["operator share", "Q_grasp+Phi", "V_task(demo s0)", "outcomes (last eval, summed)"]
    head += ["failures (last eval, summed)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    results: dict = {}
    for name in variants:
        v = VARIANTS[name]
        for method in v.methods:
            for task in tasks:
                rows = [run_summary(out / name / task / v.folder(method) / f"s{s}") for s in seeds]
                rows = [r for r in rows if r is not None]
                results.setdefault(name, {}).setdefault(method, {})[task] = rows
                if not rows:
                    continue
                evals = [
                    "-" if r["eval"] is None else f"{r['eval']:.2f}" + ("" if r["finished"] else f" [{r['step']}]")
                    for r in rows
                ]
                done = [r["eval"] for r in rows if r["finished"]]
                mean = f"{100 * np.mean(done):.0f} +- {100 * np.std(done):.0f} ({len(done)} seeds)" if done else "-"
                two = [r["last_two"] for r in rows if r["finished"] and r["last_two"] is not None]
                mean_two = f"{100 * np.mean(two):.0f} +- {100 * np.std(two):.0f}" if two else "-"
                curves = "; ".join("/".join(f"{x:.2f}".lstrip("0") for x in r["curve"]) for r in rows)
                outcomes: dict = {}
                flagged = METHOD_TABLE[method].cli == "harc" or v.shared  # the method ran with the flags
                failures: dict = {}
                for r in rows:
                    for k, n in r["outcomes"].items():
                        outcomes[k] = outcomes.get(k, 0) + n
                    for k, n in r["failures"].items():  # runs logged before these counts have none
                        failures[k] = failures.get(k, 0) + n
                cells = [
                    f"{name}: {v.label}" + (f" (`{' '.join(v.flags)}`)" if v.flags and flagged else ""),
                    method,
                    f"`{task}`",
                    ", ".join(evals),
                    mean,
                    mean_two,
                    curves or "-",
                    ", ".join(str(r["step"]) for r in rows),
                    _fmt([r["minutes"] for r in rows], ".0f"),
                    _fmt([r["updates_per_s"] for r in rows], ".1f"),
                    _fmt([r["train_success"] for r in rows]),
                    "; ".join(_windows(r["train_windows"]) for r in rows) or "-",
                    _fmt([r["operator_share"] for r in rows]),
                    _fmt([r["q_grasp_plus_phi"] for r in rows], "+.2f"),
                    _fmt([r["demo_start_value"] for r in rows]),
                    ", ".join(f"{k} {n}" for k, n in outcomes.items()) or "-",
                    ", ".join(f"{k} {n}" for k, n in failures.items()) or "-",
                ]
                lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n", results


def diagnostics_table(results: dict) -> str:
    """Markdown: the learner's diagnostics per (variant, method, task), one value per seed (docs/design.md §5)."""
    head = ["variant", "method", "task", *(label for _, label in DIAGNOSTICS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, methods in results.items():
        for method, tasks in methods.items():
            for task, rows in tasks.items():
                if not any(r.get("diagnostics") for r in rows):
                    continue
                cells = [name, method, f"`{task}`"]
                for key, _ in DIAGNOSTICS:
                    values = [r.get("diagnostics", {}).get(key) for r in rows]
                    cells.append("-" if all(v is None for v in values) else _fmt(values, ".3g"))
                lines.append("| " + " | ".join(cells) + " |")
    if len(lines) == 2:
        return ""
    return (
        f"Learner diagnostics (docs/design.md §5), the mean over each run's learner records of its last "
        f"{DIAGNOSTICS_WINDOW} env steps, one value per seed:\n\n" + "\n".join(lines) + "\n"
    )


def single_run(out: Path, name: str, task: str, seed: int) -> Path:
    """The run folder of a one-method variant's (task, seed): what the pre-registered readings compare."""
    v = VARIANTS[name]
    if len(v.methods) != 1:
        raise ValueError(f"variant {name!r} runs {len(v.methods)} methods: a reading needs one")
    return out / name / task / v.folder(v.methods[0]) / f"s{seed}"


def contrast(
    out: Path, a: str, b: str, task: str, seeds: list[int], statistic: str = "last_two", margin: float = 0.10
) -> tuple[str, str]:
    """The screenings' pre-registered reading of variant `a` against `b` (docs/results/*/README.md): per seed
    `statistic` (`last_two`: the mean of the last two evaluations; `final`: the last one), then the verdict:
    `a` **above** if its mean over the seeds is at least `margin` above `b`'s and it is higher on most seeds,
    **below** if `margin` below, else no difference the seeds can show; withheld while a run is unfinished."""
    rows, values = [], {a: [], b: []}
    for s in seeds:
        cells = []
        for name in (a, b):
            summary = run_summary(single_run(out, name, task, s))
            value = None
            if summary is not None and summary["finished"]:
                value = summary["last_two"] if statistic == "last_two" else summary["eval"]
            values[name].append(value)
            cells.append("unfinished" if value is None else f"{value:.3f}")
        rows.append(f"| s{s} | {cells[0]} | {cells[1]} |")
    head = f"| seed | `{a}` {statistic} | `{b}` {statistic} |\n|---|---|---|"
    if any(v is None for vs in values.values() for v in vs):
        return "\n".join([head, *rows]), "withheld: a run is unfinished"
    mean_a, mean_b = float(np.mean(values[a])), float(np.mean(values[b]))
    higher = sum(x > y for x, y in zip(values[a], values[b], strict=True))
    rows.append(f"| mean | {mean_a:.3f} | {mean_b:.3f} |")
    gap = mean_a - mean_b
    if gap >= margin - 1e-9 and higher > len(seeds) / 2:
        verdict = f"{a} above {b}: {gap:+.3f}, higher on {higher} of {len(seeds)} seeds"
    elif gap <= -margin + 1e-9:
        verdict = f"{a} below {b}: {gap:+.3f}, higher on {higher} of {len(seeds)} seeds"
    else:
        verdict = f"no difference {len(seeds)} seeds can show: {gap:+.3f}, {a} higher on {higher}"
    return "\n".join([head, *rows]), verdict


def operator_rule(
    out: Path, variant: str, control: str, task: str, seed: int, floor: float = 0.80, slack: int = 3
) -> tuple[str, str]:
    """The pre-registered reading of an operator schedule (docs/results/screen_pipeline/README.md, "Block's
    operator, once more"): met if the assisted training success is >= `floor` in every 5k window from 5k on
    and the last evaluation grasps in no fewer episodes than the control's less `slack` (the episodes less
    `outcome/never_grasped`); withheld while either run is unfinished."""
    lines, got = [], {}
    for name in (variant, control):
        summary = run_summary(single_run(out, name, task, seed))
        if summary is None or not summary["finished"]:
            lines.append(f"{name}: unfinished")
            continue
        grasps = summary["eval_episodes"] - summary["outcomes"]["never_grasped"]
        got[name] = (summary["train_windows"][1:], grasps)
        lines.append(f"{name}: windows from 5k {_windows(summary['train_windows'][1:])}, grasps {grasps}")
    if len(got) < 2:
        return "\n".join(lines), "withheld: a run is unfinished"
    windows, grasps = got[variant]
    low = [w for w in windows if w is None or w < floor]
    if low or grasps < got[control][1] - slack:
        why = [f"{len(low)} windows below {floor:.2f}"] if low else []
        why += [f"grasps {grasps} < {got[control][1]} - {slack}"] if grasps < got[control][1] - slack else []
        return "\n".join(lines), f"not met: {'; '.join(why)}"
    return "\n".join(lines), f"met: every window >= {floor:.2f}, grasps {grasps} >= {got[control][1]} - {slack}"


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--variants", default="all", help=f"comma-separated, from {', '.join(VARIANTS)}, or all")
    p.add_argument("--tasks", default="tennis_ball_pnp_v0", help="comma-separated env ids")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (screening: 0-2; final: 100-102)")
    p.add_argument("--steps", type=int, default=12000, help="env steps per run")
    p.add_argument("--eval-every", type=int, default=4000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=20, help="episodes per evaluation")
    p.add_argument("--num-demos", type=int, default=20, help="expert demonstrations per (task, seed)")
    p.add_argument("--obs", default="state", choices=["state", "pixels"], help="observation mode")
    p.add_argument("--image-size", type=int, default=64, help="camera size in pixels mode")
    p.add_argument("--jobs", type=int, default=2, help="runs at once, one process and one torch thread each")
    p.add_argument("--out", default="runs/screen", help="folder of the runs and the table")
    p.add_argument("--summary-only", action="store_true", help="only print and write the table")
    p.add_argument(
        "--contrast",
        metavar="A,B",
        help="only print the pre-registered reading of variant A against B on the first of --tasks (see contrast())",
    )
    p.add_argument("--statistic", default="last_two", choices=["last_two", "final"], help="what --contrast compares")
    p.add_argument("--margin", type=float, default=0.10, help="how far apart --contrast's means must be")
    p.add_argument(
        "--operator-rule",
        metavar="V,CONTROL",
        help="only print the operator schedule's reading of V against CONTROL (first task and seed; operator_rule())",
    )
    argv = list(sys.argv[1:] if argv is None else argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    args, common_flags = p.parse_args(argv[:cut]), argv[cut + 1 :]
    variants = list(VARIANTS) if args.variants == "all" else args.variants.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        p.error(f"unknown variants {unknown}; known: {', '.join(VARIANTS)}")
    tasks, seeds, out = args.tasks.split(","), [int(s) for s in args.seeds.split(",")], Path(args.out)
    for flag, value, read in (
        ("--contrast", args.contrast, lambda a, b: contrast(out, a, b, tasks[0], seeds, args.statistic, args.margin)),
        ("--operator-rule", args.operator_rule, lambda a, b: operator_rule(out, a, b, tasks[0], seeds[0])),
    ):
        if value:  # a pre-registered reading of two variants' runs, nothing trained
            pair = value.split(",")
            if len(pair) != 2 or any(v not in VARIANTS for v in pair):
                p.error(f"{flag} {value}: two known variants, A,B")
            text, verdict = read(*pair)
            print(f"{text}\n\n{verdict}")
            return {"verdict": verdict}
    budget = {**vars(args), "threads": 1}
    if not args.summary_only:
        same = ("steps", "eval_every", "eval_episodes", "num_demos", "obs", "image_size")
        try:  # one table never mixes runs made with other budgets or trainer flags
            check_settings(out, {**{k: budget[k] for k in same}, "common_flags": common_flags})
        except ValueError as err:
            p.error(str(err))
        jobs = []
        for name in variants:
            v = VARIANTS[name]
            base = config_from_args(build_parser(p.prog, "", v.methods).parse_args([*v.flags, *common_flags]))
            plain = config_from_args(build_parser(p.prog, "", v.methods).parse_args(common_flags))
            for cfg in (base, plain):
                cfg.env.obs_mode, cfg.env.image_size = args.obs, args.image_size
            for task in tasks:
                for s in seeds:  # one demo set per (task, seed, env options), shared by every variant
                    options = env_kwargs(base)
                    key = "-".join(f"{k}={options[k]}" for k in sorted(options))
                    demos = out / "demos" / task / f"s{s}-{hashlib.sha1(key.encode()).hexdigest()[:8]}.npz"
                    if not demos.exists():
                        demos.parent.mkdir(parents=True, exist_ok=True)
                        record_demos(task, args.num_demos, demos, options, seed=s)
                    for method in v.methods:
                        run_dir = out / name / task / v.folder(method) / f"s{s}"
                        if not (run_dir / "eval.json").exists():
                            # HARC's choices leave HIL-SERL as it is; the shared pipeline's apply to both
                            cfg = base if METHOD_TABLE[method].cli == "harc" or v.shared else plain
                            jobs.append(run_config(cfg, task, method, s, run_dir, demos, budget))
        train_all(jobs, args.jobs)
    text, results = table(out, variants, tasks, seeds)
    diag = diagnostics_table(results)
    text += f"\n{diag}" if diag else ""
    out.mkdir(parents=True, exist_ok=True)
    (out / "README.md").write_text(f"# Screening ({', '.join(tasks)}, seeds {args.seeds})\n\n{text}")
    (out / "results.json").write_text(json.dumps(results, indent=2))
    print(text)
    return results


if __name__ == "__main__":
    main()
