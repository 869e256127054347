"""Command-line help shared by the trainers, benchmarks and scripts: the module docstring kept as written
and every flag's default shown."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Raw description (the module docstring's layout) and `(default: ...)` after every flag's help."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and a pointer to --help, not the whole usage block."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n{self.prog}: see --help for every flag\n")


def load_script(path) -> object:
    """A script of benchmarks/ or scripts/ (folders of scripts, not packages) imported by its path (a new
    module object at each call: cache it where it is loaded repeatedly)."""
    path = Path(path).resolve()
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
