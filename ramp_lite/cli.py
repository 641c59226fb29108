"""`ramp-lite`: the planner and executor of ramp_lite from the command line.

Each subcommand lives in a module with a `register(subparsers)` function that adds
its parser and sets `func` (called with the parsed arguments, returns the exit
code). A new command is a new module listed in `COMMAND_MODULES`.

A command prints its result with `emit`, on standard output; while it runs, anything else
written to standard output (a library's banner, progress, logs) goes to standard error, so
that `--json` output parses. Modules import their heavy dependencies inside the commands that
need them: `ramp-lite retrieve` with TF-IDF loads neither torch nor a model.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
from typing import Sequence

from gcmp.errors import run_cli

_RESULTS: list = []  # the standard output each running `main` prints its result on

COMMAND_MODULES: tuple[str, ...] = ("ramp_lite.retrieve_cli", "ramp_lite.commands")


def build_parser() -> argparse.ArgumentParser:
    """The `ramp-lite` parser with every registered subcommand."""
    parser = argparse.ArgumentParser(prog="ramp-lite", description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def emit(text: str) -> None:
    """Print a command's result on the standard output of the running command."""
    print(text, file=_RESULTS[-1] if _RESULTS else sys.stdout, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one `ramp-lite` subcommand."""
    args = build_parser().parse_args(argv)
    _RESULTS.append(sys.stdout)
    try:
        with contextlib.redirect_stdout(sys.stderr):
            return int(args.func(args) or 0)
    finally:
        _RESULTS.pop()


def cli() -> None:
    """Console-script entry point."""
    sys.exit(run_cli(main))


if __name__ == "__main__":
    # run the imported module's `cli`: commands emit through `ramp_lite.cli`, not through `__main__`
    importlib.import_module("ramp_lite.cli").cli()
