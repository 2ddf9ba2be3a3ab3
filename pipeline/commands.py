"""Subcommands that orchestrate perception and simulation (light module: heavy
imports happen inside ``run``).

Examples::

    handover run recordings/demo --out out/demo [--no-safe-grasp] [--seed 0]
    handover run recordings/demo --out out/csv --estimator csv:team.csv
    handover demo [--out out/demo]
    handover evaluate ROOT [--out out/eval] [--masks gt]
    handover train-filling [--out perception/models/filling.pt]
    handover batch data/paper --out out/paper --workers 2      # 112 perceptions, 224 runs
    handover batch data/paper --out out/paper --estimator vision oracle --safe-grasp on
    handover batch data/paper --out out/paper --executor ray --address 10.0.0.5:6379

``batch`` exits 0 when every run finished ok, 1 when some run failed (each recorded with
its one-line reason), 2 on bad input (nothing finished is lost: run it again to continue).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from perception.commands import perception_args, perception_config
from replay.cli import Command
from replay.commands._batch import progress_wanted
from replay.errors import InputError
from replay.log.live import add_live_args, live_config


# -- run / demo -----------------------------------------------------------------
def _run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", help="dataset folder, a video of the recording, or ROOT/C1/<stem>")
    p.add_argument("--out", type=Path, required=True,
                   help="output folder (created): estimates.npz, run.rrd/.mcap, scores.json")
    p.add_argument("--no-safe-grasp", action="store_true", help="grasp at the centroid instead")
    p.add_argument("--estimator", default="vision", metavar="NAME",
                   help="registered estimator (handover.estimators): vision (default), oracle, "
                        "csv:FILE, npz:FILE, or yours")  # fmt: skip
    perception_args(p)
    add_live_args(p)


def _run_run(args: argparse.Namespace) -> int:
    from replay.files import output_dir

    output_dir(args.out, "--out")  # a file or unwritable: one line before any work
    from pipeline.run import run_recording

    doc = run_recording(args.recording, args.out, perception_config(args),
                        not args.no_safe_grasp, progress=progress_wanted(args.no_progress),
                        formats=() if args.no_log else ("rrd", "mcap"),
                        estimator=args.estimator, live=live_config(args))  # fmt: skip
    scores = ", ".join(f"{k} {v:.3f}" if v is not None else f"{k} n/a"
                       for k, v in doc["scores"].items())  # fmt: skip
    print(f"{doc['recording_id']}: {doc['outcome']}; {scores}")
    print(f"wrote {args.out}/scores.json " + " ".join(doc["logs"]))
    from sim.commands import unsimulated_exit

    return unsimulated_exit("run", doc["recording_id"], doc["outcome"], doc.get("reason", ""),
                            args.out)


RUN = Command("run", "perceive a recording, then simulate the handover from the estimates",
              _run_args, _run_run)  # fmt: skip


def _demo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("out/demo"),
                   help="output folder (created) for the logs, scores and estimates")
    p.add_argument("--seed", type=int, default=0, help="seed of the run's random numbers")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _demo_run(args: argparse.Namespace) -> int:
    from replay.files import output_dir

    output_dir(args.out, "--out")  # before loading anything heavy
    from perception.perceive import PerceptionConfig
    from pipeline.run import DEMO_RECORDING, run_recording

    if not DEMO_RECORDING.exists():
        raise InputError(f"{DEMO_RECORDING}: the demo recording is missing; "
                         "generate it with 'handover synth'")  # fmt: skip
    doc = run_recording(DEMO_RECORDING, args.out, PerceptionConfig(seed=args.seed),
                        progress=progress_wanted(args.no_progress))  # fmt: skip
    print(f"demo {doc['recording_id']}: {doc['outcome']}")
    print(f"logs:   {args.out}/run.rrd  {args.out}/run.mcap")
    print(f"scores: {args.out}/scores.json   estimates: {args.out}/estimates.npz")
    print(f"open:   handover view {args.out}/run.rrd    (or: rerun {args.out}/run.rrd;")
    print(f"        Foxglove: open {args.out}/run.mcap)")
    return 0


DEMO = Command("demo", "run the shipped demo recording and say where the logs are",
               _demo_args, _demo_run)  # fmt: skip


# -- evaluate ----------------------------------------------------------------------
def _evaluate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("root", type=Path, help="dataset root of synthetic recordings (with gt/)")
    p.add_argument("--out", type=Path, default=Path("out/evaluate"))
    p.add_argument("--limit", type=int, default=None, help="first N recordings only")
    p.add_argument("--log", action="store_true", help="also write each recording's .rrd/.mcap")
    perception_args(p)


def _evaluate_run(args: argparse.Namespace) -> int:
    from replay.files import output_dir

    if args.limit is not None and args.limit < 1:
        raise InputError(f"--limit {args.limit}: must be at least 1 (leave it out for all "
                         "recordings)")
    output_dir(args.out, "--out")  # a file or unwritable: one line before any work
    config = perception_config(args)
    from pipeline.evaluate import evaluate_root

    evaluate_root(args.root, args.out, config, limit=args.limit,
                  progress=progress_wanted(args.no_progress),
                  log=args.log and not args.no_log)  # fmt: skip
    return 0


EVALUATE = Command("evaluate", "perception accuracy over a dataset against ground truth",
                   _evaluate_args, _evaluate_run)  # fmt: skip


# -- train-filling ---------------------------------------------------------------------
def _train_args(p: argparse.ArgumentParser) -> None:
    from pipeline.training.train_filling import add_arguments

    add_arguments(p)


def _train_run(args: argparse.Namespace) -> int:
    from pipeline.training.train_filling import run

    return int(run(args))


TRAIN_FILLING = Command("train-filling", "train the filling classifier on synthetic crops",
                        _train_args, _train_run)  # fmt: skip


# -- batch ------------------------------------------------------------------------
def _batch_args(p: argparse.ArgumentParser) -> None:
    """Arguments of ``handover batch``."""
    p.add_argument("dataset", type=Path, help="dataset root (CCM layout, e.g. from synth --paper)")
    p.add_argument("--out", type=Path, required=True, help="results folder (resumable)")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes / Ray CPUs")
    p.add_argument("--executor", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None,
                   help="Ray cluster address (HOST:PORT or auto; default: a local instance)")
    p.add_argument("--estimator", nargs="+", default=["vision"], metavar="NAME",
                   help="registered estimators (handover.estimators: vision, oracle, csv:FILE, "
                        "npz:FILE, yours; several: one set of runs each)")  # fmt: skip
    p.add_argument("--safe-grasp", choices=("on", "off", "both"), default="both",
                   help="configurations: safe grasp on (sg), off (nosg) or both")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--filter", nargs="+", default=[], metavar="GLOB",
                   help="recording ids to run (any glob matches), e.g. 'C1/*' '*/s1_*'")
    p.add_argument("--tasks-per-worker", type=int, default=24,
                   help="replace a worker process after this many tasks (a perception or a "
                        "simulation each; keeps memory flat)")
    p.add_argument("--retry-failed", action="store_true", help="run failed runs again")
    p.add_argument("--no-progress", action="store_true")


def _batch_run(args: argparse.Namespace) -> int:
    """Run or continue the batch, rebuild the results table, print a summary."""
    import sys

    from pipeline.batch import run_batch
    from pipeline.batch_plan import BatchConfig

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
                _batch_args, _batch_run)  # fmt: skip
