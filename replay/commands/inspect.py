"""``handover inspect LOG``: what a run log holds — entities, kinds, rows, time ranges.

A bad file (missing, empty, not a log, corrupt, truncated) is one line on
stderr and exit status 2; ``--allow-truncated`` reads the complete prefix of
a log whose writer was killed.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from replay.cli import Command


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", help="a .rrd or .mcap run log")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument(
        "--allow-truncated", action="store_true",
        help="read the complete prefix of a truncated log (writer killed)",
    )  # fmt: skip


def summarize(path: str, allow_truncated: bool = False) -> dict[str, Any]:
    """A JSON-able summary of a log: metadata and, per entity, kind, rows, frames and seconds."""
    from replay.log import read_episode

    ep = read_episode(path, include_heavy=True, allow_truncated=allow_truncated)
    entities = []
    for p, ch in ep.channels.items():
        n = len(ch)
        entities.append({
            "path": p,
            "kind": ch.kind.value,
            "timeline": ch.entity.timeline.value,
            "rows": n,
            "frames": [int(ch.frames.min()), int(ch.frames.max())] if n else None,
            "sim_time_s": [float(ch.times_ns.min()) / 1e9, float(ch.times_ns.max()) / 1e9]
            if n else None,
        })  # fmt: skip
    return {
        "file": str(ep.path),
        "format": ep.format,
        "truncated": ep.truncated,
        "metadata": ep.metadata,
        "entities": entities,
    }


def _run(args: argparse.Namespace) -> int:
    summary = summarize(args.log, args.allow_truncated)
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=True, default=str))
        return 0
    meta = summary["metadata"]
    print(f"{summary['file']} ({summary['format']}"
          f"{', TRUNCATED prefix' if summary['truncated'] else ''})")  # fmt: skip
    for key in ("recording_id", "run_id", "schema_version", "package_version", "git_commit",
                "seed"):  # fmt: skip
        print(f"  {key}: {meta.get(key)}")
    width = max([len(e["path"]) for e in summary["entities"]] + [6])
    print(f"\n  {'entity':<{width}}  {'kind':<12} {'rows':>6}  {'frames':>11}  sim_time [s]")
    for e in summary["entities"]:
        frames = "-" if e["frames"] is None else f"{e['frames'][0]}–{e['frames'][1]}"
        secs = "-" if e["sim_time_s"] is None else (
            f"{e['sim_time_s'][0]:.3f}–{e['sim_time_s'][1]:.3f}")  # fmt: skip
        print(f"  {e['path']:<{width}}  {e['kind']:<12} {e['rows']:>6}  {frames:>11}  {secs}")
    return 0


COMMAND = Command(
    name="inspect",
    help="list the entities of a .rrd/.mcap run log with kinds, row counts and time ranges",
    add_arguments=_add_arguments,
    run=_run,
)
