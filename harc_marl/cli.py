"""Command-line help shared by the trainers, benchmarks and scripts: the module docstring kept as written
and every flag's default shown."""

from __future__ import annotations

import argparse


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Raw description (the module docstring's layout) and `(default: ...)` after every flag's help."""
