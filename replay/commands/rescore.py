"""``handover rescore LOG... [--c ...] [--json] [--out-log DIR]``: re-score logs.

Examples::

    handover rescore out/run.mcap                       # table of psi_h, psi_f, ... per log
    handover rescore runs/*.rrd --eta-m 0.3 --json      # other parameters, JSON on stdout
    handover rescore out/run.rrd --out-log derived/     # + derived/run-rescored.{rrd,mcap}

Exit status: 0 when every log was re-scored, 2 when any could not be read or
lacks a needed measurement (the others are still reported).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from replay.cli import Command
from replay.commands._batch import add_reading_arguments

if TYPE_CHECKING:
    from replay.rescore import RescoreResult

HELP = "re-score logged runs from their raw measurements with other parameters"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``handover rescore``."""
    from replay.scoring import HUMAN_DISTANCE_MODES, ScoreParameters

    d = ScoreParameters()
    parser.add_argument("logs", nargs="+", metavar="LOG", help=".rrd or .mcap run logs")
    parser.add_argument("--c", type=float, default=d.c, help=f"safety constant c ({d.c})")
    parser.add_argument("--margin-m", type=float, default=d.margin_m,
                        help=f"human-safety margin L = r, m ({d.margin_m})")
    parser.add_argument("--eta-m", type=float, default=d.eta_m,
                        help=f"delivery distance limit eta, m ({d.eta_m})")
    parser.add_argument("--phi-rad", type=float, default=d.phi_rad,
                        help=f"delivery tilt limit phi, rad ({d.phi_rad:.4f})")
    parser.add_argument("--a-max-m-s2", "--a-max", dest="a_max", type=float, default=d.a_max,
                        help=f"maximum acceleration a_max, m/s^2 ({d.a_max}; "
                             "--a-max is the old spelling)")
    parser.add_argument("--mu", type=float, default=d.mu, help=f"friction coefficient ({d.mu})")
    parser.add_argument("--g-m-s2", "--g", dest="g", type=float, default=d.g,
                        help=f"gravity g, m/s^2 ({d.g}; --g is the old spelling)")
    parser.add_argument("--human-distance", choices=HUMAN_DISTANCE_MODES, default="min",
                        help="robot-hand distance for psi_h: minimum over the run or at the grasp")
    parser.add_argument("--json", action="store_true", help="JSON on stdout instead of a table")
    parser.add_argument("--out-log", metavar="DIR", default=None,
                        help="also write a derived log with the new scores per input "
                             "(DIR/<name>-rescored.{rrd,mcap}; same-named inputs are kept apart)")
    add_reading_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Re-score every log; per-file results, exit 2 at the end if any failed."""
    from replay.commands._batch import run_batch
    from replay.errors import InputError
    from replay.files import output_dir, unique_stems
    from replay.rescore import format_table, read_for_rescore, rescore_episode
    from replay.scoring import ScoreParameters

    try:
        params = ScoreParameters(c=args.c, margin_m=args.margin_m, eta_m=args.eta_m,
                                 phi_rad=args.phi_rad, a_max=args.a_max, mu=args.mu, g=args.g,
                                 human_distance=args.human_distance)
    except ValueError as exc:
        raise InputError(f"bad parameter: {exc}") from None
    out_dir = output_dir(args.out_log, "--out-log") if args.out_log else None
    stems = dict(zip(args.logs, unique_stems(args.logs), strict=True))

    def work(path: str) -> tuple[RescoreResult, list[str]]:
        ep = read_for_rescore(path, allow_truncated=args.allow_truncated)
        if not ep.channels:
            raise InputError(f"{path}: no handover entities in this log; "
                             "is it a handover run log?")
        result = rescore_episode(ep, params)
        if result.truncated:
            print(f"warning: {path}: truncated log read with --allow-truncated: the scores are "
                  f"of what was logged, up to frame {result.frame} "
                  f"({result.t_ns / 1e9:.2f} s), not of the whole run", file=sys.stderr)
        written: list[str] = []
        if out_dir is not None:
            from replay.derived_log import write_rescore_log

            written = [str(p) for p in write_rescore_log(result, params, out_dir, ep.metadata,
                                                         stem=stems[path])]
        return result, written

    done, failures = run_batch(args.logs, work,
                               progress=None if args.no_progress else "rescore")
    if args.json:
        import dataclasses

        doc = {
            "parameters": dataclasses.asdict(params),
            "results": [{**r.as_dict(), "derived_logs": w} for r, w in done],
            "failures": [{"path": p, "error": m} for p, m in failures],
        }
        json.dump(doc, sys.stdout, indent=2, default=lambda o: None if o != o else o)
        sys.stdout.write("\n")
    else:
        print(format_table([r for r, _ in done], failures))
        for _, written in done:
            for w in written:
                print(f"wrote {w}")
    return 2 if failures else 0


COMMAND = Command("rescore", HELP, add_arguments, run)
