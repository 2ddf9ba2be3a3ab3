"""``handover batch``: the experiment layer (light module: heavy imports inside ``run``).

Examples::

    handover synth --paper --out data/paper --workers 2        # the 112 recordings
    handover batch data/paper --out out/paper --workers 2      # 112 perceptions, 224 runs
    handover batch data/paper --out out/paper --estimator vision oracle --safe-grasp on
    handover batch data/paper --out out/paper --executor ray --address 10.0.0.5:6379
    handover report out/paper --out out/paper-report

Exit status: 0 all runs finished ok; 1 some run failed (each recorded with its one-line
reason); 2 bad input (nothing finished is lost: run it again to continue).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from replay.cli import Command


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``handover batch``."""
    p.add_argument("dataset", type=Path, help="dataset root (CCM layout, e.g. from synth --paper)")
    p.add_argument("--out", type=Path, required=True, help="results folder (resumable)")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes / Ray CPUs")
    p.add_argument("--executor", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None,
                   help="Ray cluster address (HOST:PORT or auto; default: a local instance)")
    p.add_argument("--estimator", nargs="+", default=["vision"], metavar="NAME",
                   help="vision, oracle or csv:FILE (several: one set of runs each)")
    p.add_argument("--safe-grasp", choices=("on", "off", "both"), default="both",
                   help="configurations: safe grasp on (sg), off (nosg) or both")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--filter", nargs="+", default=[], metavar="GLOB",
                   help="recording ids to run (any glob matches), e.g. 'C1/*' '*/s1_*'")
    p.add_argument("--tasks-per-worker", type=int, default=8,
                   help="replace a worker process after this many tasks (flat memory)")
    p.add_argument("--retry-failed", action="store_true", help="run failed runs again")
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    """Run or continue the batch, rebuild the results table, print a summary."""
    from pipeline.batch import BatchConfig, run_batch

    cfg = BatchConfig(
        dataset=args.dataset, out=args.out, workers=args.workers, executor=args.executor,
        address=args.address, estimators=tuple(args.estimator), safe_grasp=args.safe_grasp,
        seed=args.seed, filter=tuple(args.filter), tasks_per_worker=args.tasks_per_worker,
        retry_failed=args.retry_failed, progress=not args.no_progress,
    )  # fmt: skip
    s = run_batch(cfg)
    print(f"{s.planned_runs} runs: {s.done_runs} done now, {s.skipped_runs} finished before, "
          f"{s.failed_runs} failed now ({s.wall_s:.0f} s)")
    for key, reason in s.failures[:20]:
        print(f"  failed {key}: {reason}", file=sys.stderr)
    print(f"table: {args.out}/results.parquet  {args.out}/results.csv")
    print(f"report: handover report {args.out} --out {args.out}/report")
    if s.input_failures:
        print(f"handover batch: error: {s.input_failures[0]}"
              + (f" (and {len(s.input_failures) - 1} more)" if len(s.input_failures) > 1 else "")
              + "; fix the recording and run again", file=sys.stderr)
        return 2
    return 1 if s.failed_runs else 0


BATCH = Command("batch", "perceive + simulate every recording of a dataset (resumable)",
                add_arguments, run)  # fmt: skip
