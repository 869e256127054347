"""`python -m trainers.hilserl --env ID`: train the HIL-SERL baseline (DESIGN §4) with HARC's CLI and outputs.

Same demos, operator, schedule and run directory as `trainers.harc`; only the losses and the gripper's
acting differ (one-head arm critic, double-DQN grasp critic on the joint observation, greedy gripper).
"""

from __future__ import annotations

from harc_marl.agents.methods import methods_of
from trainers.common import train_main


def main(argv=None) -> dict:
    return train_main("python -m trainers.hilserl", __doc__, methods_of("hilserl"), argv)


if __name__ == "__main__":
    main()
