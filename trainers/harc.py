"""`python -m trainers.harc --env ID`: train HARC (DESIGN §3), evaluate, write a run directory.

With no other argument it records 20 expert demonstrations, trains with the scripted operator,
evaluates over 20 episodes and writes config.json, metrics.jsonl, TensorBoard events, a checkpoint and
eval.json under runs/<env>-harc-<obs>-s<seed>/. Ablations run with --method.
"""

from __future__ import annotations

from harc_marl.agents.methods import methods_of
from trainers.common import train_main


def main(argv=None) -> dict:
    return train_main("python -m trainers.harc", __doc__, methods_of("harc"), argv)


if __name__ == "__main__":
    main()
