"""What the scripted operator alone achieves: success of operator-assisted episodes under a trivial policy.

The stuck rule (DESIGN §2.4) hands control back after `takeover` steps, so how often a training episode
can succeed depends on the task's length as much as on the learner. This measures it with a policy that
learns nothing: `passive` (arm still, gripper "stay") or `random` (uniform arm and gripper actions),
per task and rule setting, to size the rule before a comparison.

    python benchmarks/operator_success.py --env tennis_ball_pnp_v0 block_relocation_v0 --takeover 20 40
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

import envs
from harc_marl.config import OperatorConfig
from harc_marl.operator import ScriptedOperator

POLICIES = ("passive", "random")


def assisted_episodes(env_id: str, policy: str, rule: OperatorConfig, episodes: int, seed: int = 0) -> dict:
    """Success rate and operator share of `episodes` seeded episodes of `policy` under the scripted operator."""
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; known: {', '.join(POLICIES)}")
    env = envs.make(env_id)
    operator = ScriptedOperator(envs.make_expert(env), rule)
    rng = np.random.default_rng(seed)
    successes, shares = [], []
    for ep in range(episodes):
        _, infos = env.reset(seed=seed + ep)
        operator.reset()
        info, intervened = infos["arm"], 0
        while env.agents:
            action = operator.act(info)
            if action is None:
                if policy == "passive":
                    action = {"arm": np.zeros(6, np.float32), "gripper": 1}
                else:
                    action = {"arm": rng.uniform(-1, 1, 6).astype(np.float32), "gripper": int(rng.integers(3))}
            else:
                intervened += 1
            _, _, _, _, infos = env.step(action)
            info = infos["arm"]
        successes.append(float(info["is_success"]))
        shares.append(intervened / env.num_cycles)
    env.close()
    return {"success_rate": float(np.mean(successes)), "intervention_rate": float(np.mean(shares))}


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", nargs="*", default=list(envs.ENV_IDS), help="env ids (default: all)")
    p.add_argument("--policy", nargs="*", default=list(POLICIES), choices=POLICIES)
    p.add_argument("--takeover", nargs="*", type=int, default=[20], help="steps the operator keeps control")
    p.add_argument("--patience", nargs="*", type=int, default=[20], help="steps without progress before it does")
    p.add_argument("--episodes", type=int, default=20, help="seeded episodes per setting (seeds 0..N-1)")
    args = p.parse_args(argv)
    rows = []
    print("| env | policy | takeover | patience | success | operator share |\n|---|---|---|---|---|---|")
    for env_id, policy, takeover, patience in itertools.product(args.env, args.policy, args.takeover, args.patience):
        r = assisted_episodes(env_id, policy, OperatorConfig(patience=patience, takeover=takeover), args.episodes)
        rows.append({"env": env_id, "policy": policy, "takeover": takeover, "patience": patience, **r})
        print(
            f"| `{env_id}` | {policy} | {takeover} | {patience} | {r['success_rate']:.2f} | "
            f"{r['intervention_rate']:.2f} |",
            flush=True,
        )
    return rows


if __name__ == "__main__":
    main()
