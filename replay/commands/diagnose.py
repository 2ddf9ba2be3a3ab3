"""``handover diagnose LOG... [--json] [--out-log DIR] [--fail-on warn|error]``: automatic
failure analysis.

Examples::

    handover diagnose out/run.mcap                  # one line per finding
    handover diagnose runs/*.rrd --json             # findings of every log as JSON
    handover diagnose out/run.rrd --out-log dx/     # + dx/run-diagnosis.{rrd,mcap}: findings
                                                    #   as "finding" events on the timelines
    handover diagnose out/run.mcap --explain wi/    # + which what-if branch avoids each one

    handover diagnose out/run.mcap --fail-on error  # exit 1 when the handover failed (CI gate)

Severity: ``error`` = the handover failed (NE, drop, tip-over, robot pressing on
the person, ...), ``warn`` = a person should look at it, ``info`` = for the record.

Exit status: 2 when any log could not be read (the others are still reported);
else 1 with ``--fail-on S`` when any finding has severity S or worse; else 0.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from replay.cli import Command
from replay.commands._batch import add_reading_arguments

if TYPE_CHECKING:
    from replay.explain import Explanation
    from replay.findings import Finding

HELP = "find failures in logged runs: target switching, wrong object, hand pose, NE, drops, ..."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``handover diagnose``."""
    parser.add_argument("logs", nargs="+", metavar="LOG", help=".rrd or .mcap run logs")
    parser.add_argument("--json", action="store_true", help="JSON on stdout instead of text")
    parser.add_argument("--out-log", metavar="DIR", default=None,
                        help="also write a derived log with the findings as events per input "
                             "(DIR/<name>-diagnosis.{rrd,mcap}; same-named inputs are kept apart)")
    parser.add_argument("--fail-on", choices=("warn", "error"), default=None,
                        help="exit 1 when a finding of this severity or worse exists "
                             "(default: findings never change the exit status)")
    parser.add_argument("--explain", metavar="DIR", default=None,
                        help="try what-if branches that address each warn/error finding "
                             "(written under DIR) and say which avoid it; needs the [sim] extra")
    add_reading_arguments(parser)


def format_findings(path: str, findings: list[Finding], recording_id: str = "") -> str:
    """Terminal text for one log (its recording id in brackets when known)."""
    name = f"{path} [{recording_id}]" if recording_id else path
    if not findings:
        return f"{name}: no findings"
    lines = [f"{name}: {len(findings)} finding(s)"]
    for f in findings:
        lines.append(f"  {f.severity:<5}  {f.kind:<24} frames {f.frames:<9}  {f.summary}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Diagnose every log; per-file results, exit 2 at the end if any failed."""
    from replay.commands._batch import run_batch
    from replay.diagnose import diagnosable, diagnose
    from replay.errors import InputError
    from replay.files import output_dir, unique_stems
    from replay.findings import SEVERITIES
    from replay.log import read_episode

    out_dir = output_dir(args.out_log, "--out-log") if args.out_log else None
    stems = dict(zip(args.logs, unique_stems(args.logs), strict=True))

    def work(path: str) -> tuple[str, list[Finding], list[str], str]:
        ep = read_episode(path, allow_truncated=args.allow_truncated)
        if len(ep.channels) <= 1:
            raise InputError(f"{path}: no handover entities in this log; "
                             "is it a handover run log?")
        if not diagnosable(ep):
            raise InputError(f"{path}: neither a run nor a perception in this log (a "
                             "recording's ground truth?); diagnose a run.rrd/.mcap or a "
                             "perception.rrd/.mcap")  # fmt: skip
        findings = diagnose(ep)
        if ep.truncated:
            print(f"warning: {path}: truncated log read with --allow-truncated: the findings "
                  "are of what was logged, and what was not (a later phase, the delivery) "
                  "can make a finding that did not happen", file=sys.stderr)  # fmt: skip
        written: list[str] = []
        if out_dir is not None:
            from replay.derived_log import write_findings_log

            written = [str(p) for p in write_findings_log(ep.path, findings, out_dir,
                                                          ep.metadata, stem=stems[path])]
        if explain_dir is not None:
            from replay.explain import explain

            explained[path] = explain(ep.path, findings, explain_dir / stems[path],
                                      branch_command)
        truncated[path] = ep.truncated
        return path, findings, written, str(ep.metadata.get("recording_id", ""))

    explain_dir = output_dir(args.explain, "--explain") if args.explain else None
    explained: dict[str, list[Explanation]] = {}
    truncated: dict[str, bool] = {}
    branch_command = None
    if explain_dir is not None:
        from replay.explain import load_branch_command

        branch_command = load_branch_command()  # one line, exit 2 before any work without [sim]
    done, failures = run_batch(args.logs, work,
                               progress=None if args.no_progress else "diagnose")
    if args.json:
        doc = {
            "results": [{"path": p, "recording_id": rid, "truncated": truncated.get(p, False),
                         "findings": [f.as_dict() for f in fs],
                         "derived_logs": w,
                         "explanations": [e.as_dict() for e in explained.get(p, [])]}
                        for p, fs, w, rid in done],
            "failures": [{"path": p, "error": m} for p, m in failures],
        }
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for p, fs, written, rid in done:
            print(format_findings(f"{p} (truncated)" if truncated.get(p) else p, fs, rid))
            for w in written:
                print(f"  wrote {w}")
            if explain_dir is not None:
                from replay.explain import format_explanations

                print(format_explanations(explained.get(p, [])))
        for p, m in failures:
            print(f"{p}: ERROR {m}")
    if failures:
        return 2
    if args.fail_on:
        level = SEVERITIES.index(args.fail_on)
        if any(SEVERITIES.index(f.severity) >= level for _, fs, _, _ in done for f in fs):
            return 1
    return 0


COMMAND = Command("diagnose", HELP, add_arguments, run)
