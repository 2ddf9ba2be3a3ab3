"""``handover compare GOLDEN CANDIDATE [--tolerances FILE] [--json]``: compare two logs.

Entity by entity: presence, timelines, shapes, then values within per-unit
tolerances (see :mod:`replay.tolerances` for the file format). Works across
formats (an ``.mcap`` golden against an ``.rrd`` candidate).

Examples::

    handover compare recordings/golden/demo.mcap out/run.rrd
    handover compare golden.mcap out/run.mcap --tolerances tol.toml --json

Exit status: 0 match, 1 mismatch, 2 unreadable input or a bad tolerance file.
"""

from __future__ import annotations

import argparse
import json
import sys

from replay.cli import Command
from replay.commands._batch import add_reading_arguments

HELP = "compare a run log with a golden log, entity by entity, within tolerances"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``handover compare``."""
    parser.add_argument("golden", metavar="GOLDEN", help="the reference .mcap or .rrd log")
    parser.add_argument("candidate", metavar="CANDIDATE", help="the .mcap or .rrd log to check")
    parser.add_argument("--tolerances", metavar="FILE", default=None,
                        help="TOML or JSON tolerance file (defaults per unit suffix otherwise)")
    parser.add_argument("--json", action="store_true", help="JSON on stdout instead of text")
    add_reading_arguments(parser, progress=False)


def run(args: argparse.Namespace) -> int:
    """Compare; 0 match, 1 mismatch (InputError → 2 via the dispatcher)."""
    from replay.compare import compare_episodes, format_comparison
    from replay.log import read_episode
    from replay.tolerances import load_tolerances

    tolerances = load_tolerances(args.tolerances)
    golden = read_episode(args.golden, allow_truncated=args.allow_truncated)
    candidate = read_episode(args.candidate, allow_truncated=args.allow_truncated)
    result = compare_episodes(golden, candidate, tolerances)
    if args.json:
        json.dump({"golden": args.golden, "candidate": args.candidate, **result.as_dict()},
                  sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_comparison(result, args.golden, args.candidate))
    return 0 if result.matched else 1


COMMAND = Command("compare", HELP, add_arguments, run)
