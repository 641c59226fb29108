"""`ramp-lite`: the planner and executor of ramp_lite from the command line.

Each subcommand lives in a module with a `register(subparsers)` function that adds
its parser and sets `func` (called with the parsed arguments, returns the exit
code). A new command is a new module listed in `COMMAND_MODULES`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from gcmp.errors import run_cli

COMMAND_MODULES: tuple[str, ...] = ("ramp_lite.retrieve_cli", "ramp_lite.commands")


def build_parser() -> argparse.ArgumentParser:
    """The `ramp-lite` parser with every registered subcommand."""
    parser = argparse.ArgumentParser(prog="ramp-lite", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run one `ramp-lite` subcommand."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


def cli() -> None:
    """Console-script entry point."""
    sys.exit(run_cli(main))


if __name__ == "__main__":
    cli()
