"""Command-line help shared by the trainers, benchmarks and scripts: the module docstring kept as written
and every flag's default shown."""

from __future__ import annotations

import argparse


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Raw description (the module docstring's layout) and `(default: ...)` after every flag's help."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and a pointer to --help, not the whole usage block."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n{self.prog}: see --help for every flag\n")
