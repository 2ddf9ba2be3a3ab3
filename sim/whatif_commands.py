"""``handover resimulate`` and ``handover branch``: what-if replay of a logged run.

Examples::

    handover resimulate out/demo/run.mcap --out out/demo_again      # the run again, from its log
    handover branch out/demo/run.mcap --at-frame 200 --no-safe-grasp --out out/demo_nosg
    handover branch out/demo/run.mcap --at-frame 150 --freeze-hand --out out/demo_still
    handover branch out/demo/run.mcap --at-frame 150 --set gain=0.3 --set trigger_m=0.02 \\
        --out out/demo_slow
    handover compare out/demo/run.mcap out/demo_nosg/run.mcap        # first divergence >= 200
"""

from __future__ import annotations

import argparse
from pathlib import Path

from replay.cli import Command


def _resimulate_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="a simulator run log (.mcap or .rrd)")
    parser.add_argument("--out", required=True, type=Path, help="output folder")


def _resimulate(args: argparse.Namespace) -> int:
    from sim.commands import write_scores
    from sim.whatif import resimulate

    run = resimulate(args.log, args.out)
    write_scores(args.out, run.estimates.recording_id, run.estimates.source, run.config,
                 run.result)  # fmt: skip
    return 0


def _offset(text: str) -> tuple[float, float, float]:
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected X,Y,Z in metres") from None
    return (x, y, z)


def _branch_args(parser: argparse.ArgumentParser) -> None:
    from sim.whatif import BRANCH_PARAMETERS

    parser.add_argument("log", type=Path, help="the parent: a simulator run log (.mcap or .rrd)")
    parser.add_argument("--at-frame", type=int, required=True,
                        help="video frame K from which the changes apply (identical before)")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    grasp = parser.add_mutually_exclusive_group()
    grasp.add_argument("--no-safe-grasp", dest="safe_grasp", action="store_false", default=None,
                       help="grasp at the centroid from frame K (the paper's 'No SG')")
    grasp.add_argument("--safe-grasp", dest="safe_grasp", action="store_true",
                       help="grasp in the safe region from frame K")
    names = ", ".join(f"{n} [{lo:g}, {hi:g}]" for n, (lo, hi) in sorted(BRANCH_PARAMETERS.items()))
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help=f"a controller/gripper parameter from frame K; one of: {names}")
    parser.add_argument("--freeze-hand", action="store_true",
                        help="the person's hands hold still from frame K")
    parser.add_argument("--hand-offset", type=_offset, default=None, metavar="X,Y,Z",
                        help="the hands move by this offset (m, world) from frame K")
    parser.add_argument("--estimator", default=None, metavar="NAME",
                        help="the container pose and hands from frame K come from this "
                             "estimator (e.g. oracle: what if perception had been right from "
                             "here); shape, mass and filling stay the run's")
    parser.add_argument("--recording", default=None,
                        help="the recording --estimator reads (the run's own recording)")


def _branch(args: argparse.Namespace) -> int:
    from sim.commands import write_scores
    from sim.whatif import BranchChanges, branch, parse_set

    changes = BranchChanges(safe_grasp=args.safe_grasp, parameters=parse_set(args.set),
                            freeze_hand=bool(args.freeze_hand), hand_offset_m=args.hand_offset,
                            estimator=args.estimator, recording=args.recording)
    if changes == BranchChanges():
        print("branch: no changes given; the branch reproduces its parent")
    run = branch(args.log, int(args.at_frame), changes, args.out)
    write_scores(args.out, run.estimates.recording_id, run.estimates.source, run.config,
                 run.result)  # fmt: skip
    return 0


RESIMULATE = Command("resimulate", "simulate a logged run again from its log alone",
                     _resimulate_args, _resimulate)  # fmt: skip
BRANCH = Command("branch", "branch a logged run at a frame and continue it with changes",
                 _branch_args, _branch)  # fmt: skip


def _sweep_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="the parent: a simulator run log (.mcap or .rrd)")
    parser.add_argument("--at-frame", type=int, required=True,
                        help="video frame K from which each value applies")
    parser.add_argument("--set", required=True, metavar="NAME=V1,V2,...",
                        help="the parameter and its values (see handover branch --help)")
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _sweep(args: argparse.Namespace) -> int:
    import sys

    from replay.errors import InputError
    from sim.whatif import sweep, write_sweep_table

    name, sep, text = str(args.set).partition("=")
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"--set {args.set}: values must be numbers, e.g. gain=0.2,0.4") from None
    if not sep or not values:
        raise InputError(f"--set {args.set}: expected NAME=V1,V2,...")
    rows = sweep(args.log, int(args.at_frame), name, values, args.out, int(args.workers),
                 progress=not args.no_progress and sys.stderr.isatty())  # fmt: skip
    csv_path, png_path = write_sweep_table(rows, name, args.out)
    print(f"{'value':>10}  {'outcome':<14} psi_h   psi_f   psi_f_m delta")
    for r in rows:
        s = r.scores
        print(f"{r.value:>10g}  {r.outcome:<14} {s['human_safety_1']:.3f}   "
              f"{s['object_safety_1']:.3f}   {s['object_safety_measured_1']:.3f}   "
              f"{s['delivery_1']:.3f}")  # fmt: skip
    print(f"table: {csv_path}  plot: {png_path}")
    return 0


SWEEP = Command("sweep", "branch a logged run at a frame once per value of a parameter",
                _sweep_args, _sweep)  # fmt: skip
