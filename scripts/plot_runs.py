"""Plot learning curves of run directories: `label=DIR,DIR,...` groups -> one PNG (DESIGN §5).

.venv/bin/python scripts/plot_runs.py --out docs/tennis_state_harc.png harc=runs/a,runs/b,runs/c
"""

from __future__ import annotations

import argparse
from pathlib import Path

from harc_marl.cli import HelpFormatter
from harc_marl.runtime.report import plot_runs


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("groups", nargs="+", help="label=DIR[,DIR...]")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--title", default="", help="figure title")
    args = p.parse_args(argv)
    groups = {}
    for g in args.groups:
        label, dirs = g.split("=", 1)
        groups[label] = [Path(d) for d in dirs.split(",")]
    print(plot_runs(groups, Path(args.out), args.title))


if __name__ == "__main__":
    main()
