"""Benchmark: what-if replay of the demo's golden log (issue #14).

Run:  .venv/bin/python benchmarks/bench_whatif.py [--repeat 3] [--sweep-values 10]

In one process, best of ``--repeat``, CPU (``time.process_time``, immune to other
processes' load) and wall seconds of:

* the baseline: ``resimulate`` of ``recordings/golden/demo.mcap`` (16 s episode, full
  logging) — the cost of the original run;
* ``branch`` at the grasp frame (the first frame of the ``grasp`` phase) with
  ``--set gain=0.4`` (a controller change), target ≤ 1 s of work;
* the same branch with ``log_prefix=True`` (the prefix measured and logged as in the
  parent run: what a branch cost before the prefix was carried);
* a sweep of ``--sweep-values`` values of ``gain`` at the grasp frame with 2 worker
  processes (wall; its workers' CPU is not in this process's CPU time), target ≤ 10 s.

A branch re-runs the prefix without logging it (the loop is causal and deterministic, so
frames before K come out identical; only what the controller reads is measured) and
carries the parent's rows of the prefix into its log (``replay.carry``).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from replay.log import read_episode
from sim.whatif import BranchChanges, branch, resimulate, sweep

REPO = Path(__file__).resolve().parents[1]
GOLDEN = REPO / "recordings" / "golden" / "demo.mcap"


def grasp_frame(path: Path) -> int:
    """The frame at which the logged run entered its grasp phase."""
    ep = read_episode(path, entities=["sim/phase"])
    ch = ep.require("sim/phase")
    for frame, value in zip(ch.frames, ch.values, strict=True):
        if str(value) == "grasp":
            return int(frame)
    raise SystemExit(f"{path}: no grasp phase")


def timed(fn: object, *args: object) -> tuple[float, float]:
    """(CPU s, wall s) of ``fn(*args)``."""
    cpu, wall = time.process_time(), time.perf_counter()
    fn(*args)  # type: ignore[operator]
    return time.process_time() - cpu, time.perf_counter() - wall


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sweep-values", type=int, default=10)
    args = ap.parse_args()
    k = grasp_frame(GOLDEN)
    values = [round(0.2 + 0.6 * i / max(args.sweep_values - 1, 1), 3)
              for i in range(args.sweep_values)]  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        rows: dict[str, list[tuple[float, float]]] = {"resimulate": [], "branch": [],
                                                      "logged": [], "sweep": []}  # fmt: skip
        change = BranchChanges(parameters=(("gain", 0.4),))
        for i in range(args.repeat):
            rows["resimulate"].append(timed(resimulate, GOLDEN, root / f"re{i}"))
            rows["branch"].append(timed(branch, GOLDEN, k, change, root / f"br{i}"))
            rows["logged"].append(timed(lambda *a: branch(*a, log_prefix=True), GOLDEN, k,
                                        change, root / f"bl{i}"))  # fmt: skip
            rows["sweep"].append(timed(sweep, GOLDEN, k, "gain", values, root / f"sw{i}", 2))
    base_cpu = min(c for c, _ in rows["resimulate"])
    print(f"demo golden, grasp frame K = {k}; best of {args.repeat}")
    print(f"{'':<28} {'CPU s':>7} {'wall s':>7} {'CPU / baseline':>15}")
    for name, label in (("resimulate", "resimulate (baseline)"),
                        ("branch", "branch at K, gain=0.4"),
                        ("logged", "  same, prefix logged"),
                        ("sweep", f"sweep {len(values)} values, 2 workers")):  # fmt: skip
        cpu = min(c for c, _ in rows[name])
        wall = min(w for _, w in rows[name])
        print(f"{label:<28} {cpu:>7.2f} {wall:>7.2f} {cpu / base_cpu:>15.2f}")


if __name__ == "__main__":
    main()
