"""Shared by the batch commands: per-file results, continuing past bad inputs.

>>> ok, bad = run_batch(["a", "b"], lambda p: p.upper())
>>> ok, bad
(['A', 'B'], [])
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import TypeVar

from replay.errors import InputError

T = TypeVar("T")


def progress_wanted(no_progress: bool = False) -> bool:
    """Show a progress bar: not asked off and stderr is a terminal (never on a pipe/file)."""
    isatty = getattr(sys.stderr, "isatty", None)
    return not no_progress and bool(isatty and isatty())


def add_reading_arguments(parser: argparse.ArgumentParser, progress: bool = True) -> None:
    """``--allow-truncated`` (and ``--no-progress``) of every verb that reads logs."""
    parser.add_argument("--allow-truncated", action="store_true",
                        help="read the complete prefix of a truncated log (writer killed)")
    if progress:
        parser.add_argument("--no-progress", action="store_true",
                            help="no progress bar (there is none on a pipe anyway)")


def run_batch(
    paths: Sequence[str], work: Callable[[str], T], progress: str | None = None
) -> tuple[list[T], list[tuple[str, str]]]:
    """Apply ``work`` to every path; InputErrors become ``(path, message)`` failures.

    Failures are also printed to stderr as they happen (one line each), so a
    long batch shows bad files at once. A tqdm bar on stderr when ``progress``
    names the work, there is more than one file and stderr is a terminal.
    """
    results: list[T] = []
    failures: list[tuple[str, str]] = []
    items: Sequence[str] = paths
    bar = None
    if progress and len(paths) > 1 and progress_wanted():
        from tqdm import tqdm

        bar = tqdm(paths, desc=progress, unit="log", file=sys.stderr, leave=False)
        items = bar
    for path in items:
        try:
            results.append(work(path))
        except InputError as exc:
            message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            failures.append((path, message))
            if bar is not None:
                bar.write(f"error: {message}", file=sys.stderr)
            else:
                print(f"error: {message}", file=sys.stderr)
    if bar is not None:
        bar.close()
    return results, failures
