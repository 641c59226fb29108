"""User-facing errors and the CLI wrapper that turns them into one-line messages.

Anything a person can fix (a bad config, a missing file, a corrupt shard) raises
`GcmpError` with a message that names what and where. CLIs run through
`run_cli`, which prints that message on one line and exits with code 2 instead of
showing a traceback from deep inside a library.
"""

from __future__ import annotations

import sys
from typing import Callable, Sequence

EXIT_USER_ERROR = 2


class GcmpError(Exception):
    """An error caused by input a person can fix; its message names what and where."""


class ConfigError(GcmpError):
    """A config file or override is invalid (unknown key, bad type, impossible value)."""


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Run a CLI `main`, mapping `GcmpError` to a one-line message and exit code 2."""
    try:
        code = main(argv)
    except GcmpError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return int(code or 0)
