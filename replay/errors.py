"""Errors that reach the user as one line and exit status 2."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import ParamSpec

P = ParamSpec("P")


class InputError(Exception):
    """Bad input (a file, an argument, a log): the message is one line naming
    what and where, and what to do; the CLI prints it and exits with status 2."""

    exit_code = 2


class LogReadError(InputError):
    """A log file that cannot be read (missing, empty, truncated, foreign, corrupt)."""


class SchemaError(ValueError):
    """A value refused at the logging API (NaN where not allowed, wrong shape or kind).
    The message names the entity path."""


def cli_main(main: Callable[P, int]) -> Callable[P, int]:
    """Decorate a script's ``main`` (which returns its exit status) so that an
    :class:`InputError` it raises ends it with the line ``error: <message>`` on stderr
    and the error's ``exit_code`` (2) as the returned status, never a traceback.

    Only :class:`InputError` (and its subclasses) is caught; anything else, including
    ``SystemExit`` from argparse, passes through unchanged."""

    @functools.wraps(main)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> int:
        try:
            return main(*args, **kwargs)
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return exc.exit_code

    return wrapper
