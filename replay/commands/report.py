"""``handover report RESULTS --out REPORT [rescore parameters] [--sweep NAME=A:B:N]``.

From a batch's logs alone (no simulator): heatmaps, SG vs No-SG scatter, the
per-estimator table, counts, CORSMAL challenge scores, sweeps and the paper's
findings with our numbers beside — PNG + CSV + one self-contained report.html.

Examples::

    handover report out/paper --out out/paper-report
    handover report out/paper --out out/report-c99 --c 0.99
    handover report out/paper --out out/sweep --sweep c=0.9:0.999:12 --sweep eta_m=0.1:0.5:9
"""

from __future__ import annotations

import argparse

from replay.cli import Command

HELP = "the paper's figures and tables of a batch, re-scored from its logs (HTML + PNG + CSV)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``handover report``."""
    from replay.episode_scores import HUMAN_DISTANCE_MODES, ScoreParameters

    d = ScoreParameters()
    parser.add_argument("results", help="results folder of 'handover batch'")
    parser.add_argument("--out", required=True, help="report folder")
    parser.add_argument("--c", type=float, default=d.c, help=f"safety constant c ({d.c})")
    parser.add_argument("--margin-m", type=float, default=d.margin_m, help="L = r, m")
    parser.add_argument("--eta-m", type=float, default=d.eta_m, help="delivery distance limit, m")
    parser.add_argument("--phi-rad", type=float, default=d.phi_rad, help="tilt limit, rad")
    parser.add_argument("--a-max", type=float, default=d.a_max, help="max acceleration, m/s^2")
    parser.add_argument("--mu", type=float, default=d.mu, help="friction coefficient")
    parser.add_argument("--g", type=float, default=d.g, help="gravity, m/s^2")
    parser.add_argument("--human-distance", choices=HUMAN_DISTANCE_MODES, default="min")
    parser.add_argument("--sweep", action="append", default=[], metavar="NAME=START:STOP:N",
                        help="curves of the mean scores over one parameter (repeatable)")
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="processes reading the logs (default: the usable CPUs)")
    parser.add_argument("--no-cache", action="store_true",
                        help="diagnose every run again (default: reuse the findings cached in "
                             "RESULTS/.cache/ for logs whose content digest is unchanged)")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    """Build the report and say where it is."""
    from pathlib import Path

    from replay.episode_scores import ScoreParameters
    from replay.errors import InputError
    from replay.report.build import build_report, parse_sweep

    try:
        params = ScoreParameters(c=args.c, margin_m=args.margin_m, eta_m=args.eta_m,
                                 phi_rad=args.phi_rad, a_max=args.a_max, mu=args.mu, g=args.g,
                                 human_distance=args.human_distance)  # fmt: skip
    except ValueError as exc:
        raise InputError(f"bad score parameter: {exc}") from None
    sweeps = [parse_sweep(s) for s in args.sweep]
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs {args.jobs}: need at least 1")
    page = build_report(Path(args.results), Path(args.out), params, sweeps,
                        progress=not args.no_progress, jobs=args.jobs,
                        use_cache=not args.no_cache)  # fmt: skip
    print(f"wrote {page} (figures .png and tables .csv beside it)")
    return 0


COMMAND = Command("report", HELP, add_arguments, run)
