"""``handover diagnose LOG... [--json] [--out-log DIR]``: automatic failure analysis.

Examples::

    handover diagnose out/run.mcap                  # one line per finding
    handover diagnose runs/*.rrd --json             # findings of every log as JSON
    handover diagnose out/run.rrd --out-log dx/     # + dx/run-diagnosis.{rrd,mcap}: findings
                                                    #   as "finding" events on the timelines
    handover diagnose out/run.mcap --explain wi/    # + which what-if branch avoids each one

Exit status: 0 when every log was diagnosed (findings or not), 2 when any
could not be read (the others are still reported).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from replay.cli import Command

if TYPE_CHECKING:
    from replay.explain import Explanation
    from replay.findings import Finding

HELP = "find failures in logged runs: target switching, wrong object, hand pose, NE, drops, ..."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``handover diagnose``."""
    parser.add_argument("logs", nargs="+", metavar="LOG", help=".rrd or .mcap run logs")
    parser.add_argument("--json", action="store_true", help="JSON on stdout instead of text")
    parser.add_argument("--out-log", metavar="DIR", default=None,
                        help="also write a derived log with the findings as events per input")
    parser.add_argument("--explain", metavar="DIR", default=None,
                        help="try what-if branches that address each warn/error finding "
                             "(written under DIR) and say which avoid it; needs the [sim] extra")


def format_findings(path: str, findings: list[Finding]) -> str:
    """Terminal text for one log."""
    if not findings:
        return f"{path}: no findings"
    lines = [f"{path}: {len(findings)} finding(s)"]
    for f in findings:
        lines.append(f"  {f.severity:<5}  {f.kind:<24} frames {f.frames:<9}  {f.summary}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Diagnose every log; per-file results, exit 2 at the end if any failed."""
    from pathlib import Path

    from replay.commands._batch import run_batch
    from replay.diagnose import diagnose
    from replay.errors import InputError
    from replay.log import read_episode

    out_dir = Path(args.out_log) if args.out_log else None

    def work(path: str) -> tuple[str, list[Finding], list[str]]:
        ep = read_episode(path)
        if len(ep.channels) <= 1:
            raise InputError(f"{path}: no handover entities in this log; "
                             "is it a handover run log?")
        findings = diagnose(ep)
        written: list[str] = []
        if out_dir is not None:
            from replay.derived_log import write_findings_log

            written = [str(p) for p in write_findings_log(ep.path, findings, out_dir,
                                                          ep.metadata)]
        if explain_dir is not None:
            from replay.explain import explain

            stem = Path(path).parent.name or Path(path).stem
            explained[path] = explain(ep.path, findings, explain_dir / stem)
        return path, findings, written

    explain_dir = Path(args.explain) if args.explain else None
    explained: dict[str, list[Explanation]] = {}
    if explain_dir is not None:
        from replay.explain import load_branch_command

        load_branch_command()  # one line and exit 2 before any work when [sim] is missing
    done, failures = run_batch(args.logs, work, progress="diagnose")
    if args.json:
        doc = {
            "results": [{"path": p, "findings": [f.as_dict() for f in fs], "derived_logs": w,
                         "explanations": [e.as_dict() for e in explained.get(p, [])]}
                        for p, fs, w in done],
            "failures": [{"path": p, "error": m} for p, m in failures],
        }
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for p, fs, written in done:
            print(format_findings(p, fs))
            for w in written:
                print(f"  wrote {w}")
            if explain_dir is not None:
                from replay.explain import format_explanations

                print(format_explanations(explained.get(p, [])))
        for p, m in failures:
            print(f"{p}: ERROR {m}")
    return 2 if failures else 0


COMMAND = Command("diagnose", HELP, add_arguments, run)
