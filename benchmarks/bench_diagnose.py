"""Precision and recall of every failure detector on the labelled corpus, and diagnose's cost.

Usage (from the repository root)::

    nice -n 10 .venv/bin/python benchmarks/bench_diagnose.py [--out out/bench_diagnose]

Builds the corpus of ``benchmarks/diagnose_corpus.py`` (≥ 40 runs; the two scripted
failures are simulated once and reused), diagnoses every log, and matches findings to
labels: a finding (severity warn or error) matches a label when the kind agrees and the
frame ranges overlap. Per detector: precision = matched findings / findings, recall =
matched labels / labels; a clean run must have no warn or error finding at all. Prints the
table and writes ``bench_diagnose.csv`` (one row per detector), ``bench_diagnose_runs.csv``
(one row per run: labels, findings, misses, false alarms) and ``bench_diagnose.png``.
Also times ``diagnose`` per log (reading + detectors, CPU seconds after start-up, wall
time beside; the machine is shared); target ≤ 0.5 s.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from benchmarks.diagnose_corpus import CorpusRun, Label, build_corpus  # noqa: E402
from replay.diagnose import DETECTORS, diagnose  # noqa: E402
from replay.findings import Finding  # noqa: E402
from replay.log import read_episode  # noqa: E402

KIND_DETECTOR = {
    "target_switching": "target_switching", "wrong_object": "wrong_object",
    "hand_missing": "hand_pose", "hand_implausible": "hand_pose", "hand_jump": "hand_pose",
    "hands_swapped": "hand_pose", "no_safe_region": "no_safe_region",
    "not_executed": "not_executed", "arm_cannot_follow": "arm_cannot_follow",
    "robot_collision": "robot_collision", "slip": "slip_or_drop", "drop": "slip_or_drop",
    "tip_over": "delivery", "missed_delivery": "delivery",
    "perception_sim_mismatch": "perception_sim_mismatch",
}
TARGET_PRECISION, TARGET_RECALL, TARGET_SECONDS = 0.95, 0.9, 0.5


def _overlap(f: Finding, lb: Label) -> bool:
    return f.kind == lb.kind and f.frame_start <= lb.frame_end and f.frame_end >= lb.frame_start


def score(runs: list[CorpusRun], findings: dict[str, list[Finding]]) -> tuple[
        dict[str, dict[str, float]], list[dict[str, object]]]:
    """Per-kind counts (tp findings, findings, matched labels, labels) and per-run rows."""
    per: dict[str, dict[str, float]] = {k: {"findings": 0, "tp": 0, "labels": 0, "found": 0}
                                        for k in KIND_DETECTOR}
    rows = []
    for run in runs:
        got = [f for f in findings[run.name] if f.severity in ("warn", "error")]
        false_alarms = [f for f in got if not any(_overlap(f, lb) for lb in run.labels)]
        missed = [lb for lb in run.labels if not any(_overlap(f, lb) for f in got)]
        for f in got:
            per[f.kind]["findings"] += 1
            per[f.kind]["tp"] += f not in false_alarms
        for lb in run.labels:
            per[lb.kind]["labels"] += 1
            per[lb.kind]["found"] += lb not in missed
        rows.append({"run": run.name, "source": run.source,
                     "labels": " ".join(f"{lb.kind}@{lb.frame_start}-{lb.frame_end}"
                                        for lb in run.labels),
                     "findings": " ".join(f"{f.kind}:{f.severity}@{f.frames}" for f in got),
                     "missed": " ".join(lb.kind for lb in missed),
                     "false_alarms": " ".join(f"{f.kind}@{f.frames}" for f in false_alarms)})
    return per, rows


def main(argv: list[str] | None = None) -> int:
    """Build, diagnose, score, print, write CSV + PNG; exit 1 when a target is missed."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "out" / "bench_diagnose")
    args = ap.parse_args(argv)
    runs = build_corpus(args.out / "corpus")
    findings: dict[str, list[Finding]] = {}
    seconds: list[float] = []  # CPU seconds of work per log (the machine is shared)
    wall: list[float] = []
    diagnose(read_episode(runs[0].path))  # start-up (imports, first-call caches) not counted
    for run in runs:
        t0, c0 = time.perf_counter(), time.process_time()
        findings[run.name] = diagnose(read_episode(run.path))
        seconds.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
    per, rows = score(runs, findings)
    by_detector: dict[str, dict[str, float]] = {}
    for kind, c in per.items():
        d = by_detector.setdefault(KIND_DETECTOR[kind], {"findings": 0, "tp": 0, "labels": 0,
                                                         "found": 0})
        for k in d:
            d[k] += c[k]
    assert set(by_detector) == set(DETECTORS), set(DETECTORS) ^ set(by_detector)
    table = []
    ok = True
    for det, c in by_detector.items():
        precision = c["tp"] / c["findings"] if c["findings"] else float("nan")
        recall = c["found"] / c["labels"] if c["labels"] else float("nan")
        good = (precision != precision or precision >= TARGET_PRECISION) and (
            recall == recall and recall >= TARGET_RECALL)
        ok &= good
        table.append({"detector": det, "labels": int(c["labels"]), "findings": int(c["findings"]),
                      "true_positives": int(c["tp"]), "precision": precision, "recall": recall,
                      "meets_target": good})
    clean = [r for r in runs if r.clean]
    noisy = [r.name for r in clean if any(f.severity in ("warn", "error")
                                          for f in findings[r.name])]
    ok &= not noisy
    n_src = {s: sum(r.source == s for r in runs) for s in ("synthetic", "simulated", "injected")}
    print(f"corpus: {len(runs)} runs ({', '.join(f'{v} {k}' for k, v in n_src.items())}), "
          f"{sum(len(r.labels) for r in runs)} labels, {len(clean)} clean")
    print(f"{'detector':<24} {'labels':>6} {'found':>6} {'tp':>4} {'precision':>9} {'recall':>7}")
    for t in table:
        print(f"{t['detector']:<24} {t['labels']:>6} {t['findings']:>6} {t['true_positives']:>4} "
              f"{t['precision']:>9.3f} {t['recall']:>7.3f}{'' if t['meets_target'] else '  MISS'}")
    print(f"clean runs with a warn/error finding: {len(noisy)} {noisy if noisy else ''}")
    for r in rows:
        if r["missed"] or r["false_alarms"]:
            print(f"  {r['run']}: missed [{r['missed']}] false alarms [{r['false_alarms']}]")
    mean_s, max_s = sum(seconds) / len(seconds), max(seconds)
    print(f"diagnose per log (read + detectors, CPU s after start-up): mean {mean_s:.3f} s, "
          f"max {max_s:.3f} s (target <= {TARGET_SECONDS} s); wall mean "
          f"{sum(wall) / len(wall):.3f} s, max {max(wall):.3f} s; load average "
          f"{os.getloadavg()[0]:.1f}")
    ok &= max_s <= TARGET_SECONDS
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "bench_diagnose.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    with open(args.out / "bench_diagnose_runs.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[*rows[0], "cpu_s", "wall_s"])
        w.writeheader()
        w.writerows([{**r, "cpu_s": f"{c:.4f}", "wall_s": f"{t:.4f}"}
                     for r, c, t in zip(rows, seconds, wall, strict=True)])
    _plot(table, seconds, args.out / "bench_diagnose.png")
    print(f"wrote {args.out}/bench_diagnose.csv, bench_diagnose_runs.csv, bench_diagnose.png")
    return 0 if ok else 1


def _plot(table: list[dict[str, object]], seconds: list[float], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [3, 1]})
    names = [str(t["detector"]) for t in table]
    x = np.arange(len(names))
    prec = [float(t["precision"]) for t in table]  # type: ignore[arg-type]
    rec = [float(t["recall"]) for t in table]  # type: ignore[arg-type]
    ax.bar(x - 0.2, np.nan_to_num(prec, nan=0), 0.4, label="precision")
    ax.bar(x + 0.2, np.nan_to_num(rec, nan=0), 0.4, label="recall")
    ax.axhline(TARGET_PRECISION, color="C0", ls="--", lw=0.8)
    ax.axhline(TARGET_RECALL, color="C1", ls="--", lw=0.8)
    ax.set_xticks(x, names, rotation=35, ha="right")
    ax.set_ylim(0, 1.05)
    ax.set_title("diagnose: per-detector precision / recall on the labelled corpus")
    ax.legend(loc="lower left")
    bx.hist(seconds, bins=20)
    bx.axvline(TARGET_SECONDS, color="r", ls="--")
    bx.set_xlabel("CPU s per log (read + diagnose)")
    bx.set_title("cost per log")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
