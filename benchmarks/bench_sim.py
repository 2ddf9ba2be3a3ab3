"""Benchmark: a ~10-s simulated handover with full logging vs logging off, one process.

Run:  .venv/bin/python benchmarks/bench_sim.py [--iterations 150 50 30] [--pairs 5]

The episode is the scripted "low" case (exact estimates) where the person
holds the cup still for 4 s before the handover starts, so the robot waits,
approaches, grasps, holds, delivers and releases: ≈ 10 s of simulated time
(2,400 physics steps at 240 Hz). Reported per solver-iteration count:
simulated seconds, CPU seconds (``time.process_time``: one core, includes
Rerun's writer threads, immune to other processes' load), wall seconds, the
real-time factor (sim s / CPU s) and the logging overhead (full logging
rrd+mcap ÷ logging off, CPU time).

Runs alternate off, on, off, on, ... (``--pairs`` of them) so that a change
in the machine's load hits both variants alike; the table gives the best of
each and the median of the per-pair ratios. The last column is the logging
cost alone: every ``log()`` call of one episode captured, then replayed into
a ``RunLog(formats=("rrd", "mcap"))`` without the physics (best of 10).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from replay.log import RunLog
from replay.schema import PHYSICS_RATE_HZ
from sim.episode import EpisodeConfig, run_episode
from sim.scripted import scripted_case


def run_once(iterations: int, formats: tuple[str, ...], out: Path,
             capture: list[tuple[Any, ...]] | None = None) -> tuple[float, float, float]:
    """(simulated s, CPU s, wall s) of one episode; ``capture`` collects its log calls."""
    case = scripted_case("low", n_frames=150)
    cfg = EpisodeConfig(solver_iterations=iterations, start_frame=120, cache_dir=out / "cache")
    cpu0, wall0 = time.process_time(), time.perf_counter()
    with RunLog(out, recording_id=case.estimates.recording_id, formats=formats) as log:
        if capture is not None:
            _capture_calls(log, capture)
        result = run_episode(case.estimates, case.true_mass_kg, cfg, log)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    if result.outcome != "delivered":
        raise SystemExit(f"benchmark episode ended {result.outcome}, expected delivered")
    return result.n_steps / PHYSICS_RATE_HZ, cpu, wall


def _capture_calls(log: RunLog, calls: list[tuple[Any, ...]]) -> None:
    """Record every log()/log_static() call made on ``log`` (instance attributes shadow
    the methods; the originals still run)."""
    log_row, log_static = log.log, log.log_static

    def row(entity: Any, value: Any, *, frame: int | None = None,
            step: int | None = None) -> None:  # fmt: skip
        calls.append(("row", entity, value, frame, step))
        log_row(entity, value, frame=frame, step=step)

    def static(entity: Any, value: Any) -> None:
        calls.append(("static", entity, value, None, None))
        log_static(entity, value)

    log.log, log.log_static = row, static  # type: ignore[method-assign]


def logging_alone(calls: list[tuple[Any, ...]], out: Path, repeats: int = 10) -> float:
    """Best CPU s of replaying ``calls`` into a RunLog writing both formats."""
    best = float("inf")
    for k in range(repeats):
        cpu0 = time.process_time()
        with RunLog(out / f"replay{k}", recording_id="bench") as log:
            for kind, entity, value, frame, step in calls:
                if kind == "row":
                    log.log(entity, value, frame=frame, step=step)
                elif not entity.path.startswith("meta/"):
                    log.log_static(entity, value)
        best = min(best, time.process_time() - cpu0)
    return best


def main() -> None:
    """Print a markdown table of the measurements."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, nargs="+", default=[150, 50, 30])
    ap.add_argument("--pairs", type=int, default=7, help="off/on pairs per row")
    args = ap.parse_args()
    print(f"{args.pairs} alternating off/on pairs per row; CPU = process time")
    print("| solver iterations | sim s | CPU s off (best) | CPU s rrd+mcap (best) "
          "| wall s rrd+mcap (best) | real-time factor (logged, CPU) "
          "| logging overhead: best ÷ best | median of pair ratios | logging alone, CPU s |")
    print("|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        # imports (rerun and mcap are imported by the first logged run), URDF, caches
        run_once(10, (), root / "warm_off")
        run_once(10, ("rrd", "mcap"), root / "warm_on")
        for it in args.iterations:
            offs, ons = [], []
            calls: list[tuple[Any, ...]] = []
            for k in range(args.pairs):
                offs.append(run_once(it, (), root / f"off{it}_{k}"))
                ons.append(run_once(it, ("rrd", "mcap"), root / f"on{it}_{k}",
                                    calls if k == 0 else None))  # fmt: skip
            off = min(offs, key=lambda r: r[1])
            on = min(ons, key=lambda r: r[1])
            paired = statistics.median(b[1] / a[1] for a, b in zip(offs, ons, strict=True))
            alone = logging_alone(calls, root / f"alone{it}")
            print(f"| {it} | {on[0]:.2f} | {off[1]:.3f} | {on[1]:.3f} | {on[2]:.2f} "
                  f"| {on[0] / on[1]:.1f}x | {on[1] / off[1]:.2f}x | {paired:.2f}x "
                  f"| {alone:.3f} ({len(calls)} calls) |")


if __name__ == "__main__":
    main()
