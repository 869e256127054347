"""Plot learning curves of run directories: `label=DIR,DIR,...` groups -> one PNG (DESIGN §5).

.venv/bin/python scripts/plot_runs.py --out docs/tennis_state_harc.png harc=runs/a,runs/b,runs/c
"""

from __future__ import annotations

import argparse
from pathlib import Path

from harc_marl.report import plot_runs


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("groups", nargs="+", help="label=DIR[,DIR...]")
    p.add_argument("--out", required=True)
    p.add_argument("--title", default="")
    args = p.parse_args()
    groups = {}
    for g in args.groups:
        label, dirs = g.split("=", 1)
        groups[label] = [Path(d) for d in dirs.split(",")]
    print(plot_runs(groups, Path(args.out), args.title))


if __name__ == "__main__":
    main()
