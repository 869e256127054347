"""What the scripted operator alone achieves: success and operator share under policies of rising quality.

The operator's rule (DESIGN §2.4) decides whether a training episode can succeed before anything is
learned. This measures it with policies that learn nothing: `passive` (arm still, gripper "stay"),
`random` (uniform arm and gripper actions), `drift` (one uniform arm action held for the whole
episode, uniform gripper actions: a young policy with a biased mean), `expert50` (each step the
scripted expert's action with probability 0.5, else a random one), `early_release` (the expert, but while
it holds an object off the goal it opens the gripper with probability 0.05 per step: the learned
policies' commonest failure, `failure_modes.py`) and `expert` (the scripted expert itself), per task and
rule setting (`--loss-patience`, `--deadline`: the operator's repair delay and end-of-episode takeover).
Targets: random + default rule >= 80 % success on every task, passive, expert50 and early_release
>= 90 %, and the operator's share
falls as the policy improves (0 for the expert: it never takes over from progress).

    python benchmarks/operator_success.py                       # every task, the default (stage) rule
    python benchmarks/operator_success.py --env block_relocation_v0 --release steps --takeover 20 40
    python benchmarks/operator_success.py --env block_relocation_v0 --policy early_release --loss-patience 3 20

`--run RUN_DIR ...` adds a trained run's own policy (its checkpoint's actors, acting as in its training:
arm sampled, the gripper as `gripper_collect` says) on the run's env: the operator's rule against the
policy whose training data it shaped, e.g. a block run at 30k whose assisted success fell with the
policy's share, under other rules, without training again:

    python benchmarks/operator_success.py --run runs/block-s0 --deadline 0 100 --patience 0 10
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

import envs
from envs.interfaces import OPEN
from harc_marl.cli import HelpFormatter
from harc_marl.config import OperatorConfig
from harc_marl.hil.operator import ScriptedOperator, holding_off_goal, with_task_defaults
from harc_marl.runtime.rollout import run_episode

POLICIES = ("passive", "random", "drift", "expert50", "early_release", "expert")
EARLY_RELEASE_P = 0.05  # early_release: chance per step of opening on a held object off the goal


def _policy_action(policy: str, expert, rng: np.random.Generator, drift: np.ndarray, info: dict) -> dict:
    if policy == "early_release":
        action = expert.act()  # the expert's step is always taken, so its plan stays in step with the world
        return {**action, "gripper": OPEN} if holding_off_goal(info) and rng.random() < EARLY_RELEASE_P else action
    if policy == "passive":
        return {"arm": np.zeros(6, np.float32), "gripper": 1}
    if policy == "drift":
        return {"arm": drift, "gripper": int(rng.integers(3))}
    if policy == "expert" or (policy == "expert50" and rng.random() < 0.5):
        return expert.act()
    return {"arm": rng.uniform(-1, 1, 6).astype(np.float32), "gripper": int(rng.integers(3))}


def run_policy(run, seed: int):
    """A trained run's (`trainer.load_run`) env and its policy as it acts in training, its sampling
    stream seeded with `seed`: `act(obs) -> action`."""
    from trainers.common import make_env  # torch and the learner only when a run is asked for

    run.policy.seed(seed)
    greedy = run.cfg.agent.gripper_collect == "greedy"

    def act(obs: dict) -> dict:
        a_c, a_d = run.policy.act(obs["arm"], obs["gripper"], greedy_gripper=greedy)
        return {"arm": a_c, "gripper": a_d}

    return make_env(run.cfg), act


def assisted_episodes(env_id: str, policy: str, rule: OperatorConfig, episodes: int, seed: int = 0, run=None) -> dict:
    """Success rate and operator share of `episodes` seeded episodes of `policy` under the scripted operator
    (with `run`, a loaded run: its policy on its env; `env_id` and `policy` are then only labels)."""
    run_act = None
    if run is not None:
        env, run_act = run_policy(run, seed)
    elif policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; known: {', '.join(POLICIES)}")
    else:
        env = envs.make(env_id, obs_mode="state")
    rule = with_task_defaults(rule, env.operator_defaults)
    operator = ScriptedOperator(envs.make_expert(env), rule, max_steps=env.max_cycles)
    own_expert = envs.make_expert(env)  # the policy's own copy (its wait counter is its own)
    rng = np.random.default_rng(seed)
    successes, shares, steps = [], [], []
    for ep in range(episodes):
        operator.reset()
        own_expert.reset()
        intervened = [0]
        drift = rng.uniform(-1, 1, 6).astype(np.float32)

        def act(obs, info, drift=drift, intervened=intervened):
            action = operator.act(info)
            if action is None:
                return run_act(obs) if run_act else _policy_action(policy, own_expert, rng, drift, info)
            intervened[0] += 1
            return action

        info, n = run_episode(env, act, seed=seed + ep)
        operator.end_episode(bool(info["is_success"]))  # as the trainer does: the floor schedules count it
        successes.append(float(info["is_success"]))
        shares.append(intervened[0] / n)
        steps.append(n)
    env.close()
    return {
        "success_rate": float(np.mean(successes)),
        "intervention_rate": float(np.mean(shares)),
        "episode_steps": float(np.mean(steps)),
        "patience": rule.patience,
        "takeover": rule.takeover,
        "loss_patience": rule.loss_patience,
        "deadline": rule.deadline,
    }


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--env", nargs="*", default=list(envs.ENV_IDS), help="env ids (default: all)")
    p.add_argument(
        "--policy", nargs="*", default=None, choices=POLICIES, help="policies (default: all; with --run: none)"
    )
    p.add_argument("--release", nargs="*", default=["stage"], choices=["stage", "steps"], help="hand-back rules")
    p.add_argument("--takeover", nargs="*", type=int, default=[0], help="takeover lengths (0: the task's default)")
    p.add_argument("--patience", nargs="*", type=int, default=[0], help="patience values (0: the task's default)")
    default = OperatorConfig()
    p.add_argument(
        "--loss-patience", nargs="*", type=int, default=[default.loss_patience], help="repair delays (steps)"
    )
    p.add_argument("--deadline", nargs="*", type=int, default=[default.deadline], help="end takeovers (0: none)")
    p.add_argument(
        "--success-floor", type=float, default=default.success_floor, help="below this share of the last 20 successes"
    )
    p.add_argument("--floor-patience", type=int, default=default.floor_patience, help="the patience below the floor")
    p.add_argument("--floor-deadline", type=int, default=default.floor_deadline, help="the deadline below the floor")
    p.add_argument("--episodes", type=int, default=20, help="seeded episodes per setting (seeds 0..N-1)")
    p.add_argument(
        "--run", nargs="*", default=[], metavar="RUN_DIR", help="trained runs whose policies to measure (their envs)"
    )
    args = p.parse_args(argv)
    policies = args.policy if args.policy is not None else ([] if args.run else list(POLICIES))
    measured = [(env_id, policy, None) for env_id in args.env for policy in policies]
    for run_dir in args.run:  # the runs' policies, each on its own env, loaded once
        if not (Path(run_dir) / "checkpoint.pt").is_file():
            p.error(f"--run {run_dir}: no checkpoint.pt there (a run folder of trainers.harc / trainers.hilserl)")
        from harc_marl.runtime.trainer import load_run  # torch and the learner only when a run is asked for

        run = load_run(run_dir)
        if run.cfg.env.backend != "sim":
            p.error(f"--run {run_dir}: the scripted operator needs the sim (backend {run.cfg.env.backend!r})")
        measured.append((run.cfg.train.env, f"run:{run_dir}", run))
    rows = []
    print(
        "| env | policy | release | takeover | patience | loss patience | deadline | success | operator share "
        "| episode steps |\n|---|---|---|---|---|---|---|---|---|---|"
    )
    settings = itertools.product(args.release, args.takeover, args.patience, args.loss_patience, args.deadline)
    for (release, takeover, patience, loss_patience, deadline), (env_id, policy, run) in itertools.product(
        settings, measured
    ):
        rule = OperatorConfig(
            patience=patience,
            takeover=takeover,
            release=release,
            loss_patience=loss_patience,
            deadline=deadline,
            success_floor=args.success_floor,
            floor_patience=args.floor_patience,
            floor_deadline=args.floor_deadline,
        )
        r = assisted_episodes(env_id, policy, rule, args.episodes, run=run)
        rows.append({"env": env_id, "policy": policy, "release": release, **r})
        print(
            f"| `{env_id}` | {policy} | {release} | {r['takeover']} | {r['patience']} | {r['loss_patience']} | "
            f"{r['deadline']} | {r['success_rate']:.2f} | {r['intervention_rate']:.2f} | {r['episode_steps']:.0f} |",
            flush=True,
        )
    print(targets_line(rows))
    return rows


# success the default rule must reach against these policies (a task's repair delay, TaskConfig's
# operator_loss_patience, is the longer one only where every target still holds with it)
TARGETS = {"random": 0.8, "passive": 0.9, "expert50": 0.9, "early_release": 0.9}


def targets_line(rows: list[dict]) -> str:
    """Whether each measured (task, policy) with a target (`TARGETS`) reaches it."""
    checked = [r for r in rows if r["policy"] in TARGETS and r["release"] == "stage"]
    if not checked:
        return f"targets: none measured (they apply to the policies {', '.join(TARGETS)} with --release stage)"
    misses = [
        f"{r['env']} {r['policy']} {r['success_rate']:.2f}" for r in checked if r["success_rate"] < TARGETS[r["policy"]]
    ]
    head = "targets (" + ", ".join(f"{policy} >= {share:.2f}" for policy, share in TARGETS.items()) + ")"
    return f"{head}: {'all met' if not misses else 'missed: ' + ', '.join(misses)}"


if __name__ == "__main__":
    main()
