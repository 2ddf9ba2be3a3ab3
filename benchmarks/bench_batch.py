"""Benchmark of ``handover batch`` and ``handover report`` (figures in benchmarks/README.md).

Runs the same subset of a dataset (default: the first ``--recordings`` of
``handover synth --paper``, interleaved over containers, vision estimates, safe
grasp on and off) into fresh results folders with the local executor at each
``--workers`` count and, with ``--ray``, on a local Ray instance with the largest
count; prints runs per minute, the scaling, Ray's overhead against the local
executor and the workers' peak RSS (from each task's ``ru_maxrss``). Then
times ``handover report`` in a fresh process on ``--report-logs`` run logs
(the finished runs of ``--report-from``, copied under new keys until there
are enough) and reads its peak RSS (``VmHWM``). Extrapolates the 112-recording
experiment from the measured per-run cost (labelled as such).

    .venv/bin/python benchmarks/bench_batch.py --dataset /tmp/paper --recordings 4 \
        --workers 1 2 --ray --report-from /tmp/paper_results --report-logs 224
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pipeline.batch import run_batch  # noqa: E402
from pipeline.batch_plan import BatchConfig, plan_recordings  # noqa: E402


def subset(dataset: Path, n: int) -> tuple[str, ...]:
    """The ids of ``n`` recordings spread over containers (every k-th of the sorted set)."""
    recs = plan_recordings(dataset, None)
    ordered = sorted(recs, key=lambda r: (r.stem, r.container_id))
    return tuple(r.recording_id for r in ordered[:n])


def time_batch(dataset: Path, ids: tuple[str, ...], workers: int, executor: str,
               estimator: str, tasks_per_worker: int = 24) -> dict[str, Any]:  # fmt: skip
    """One fresh batch of ``ids``; wall time, runs, runs/min, CPU seconds (the workers' own,
    and the driver's), the workers' peak RSS and its growth from a worker's first task to
    its last (flat memory: ~0)."""
    out = Path(tempfile.mkdtemp(prefix=f"bench-batch-{executor}{workers}-"))
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        s = run_batch(BatchConfig(dataset=dataset, out=out / "res", workers=workers,
                                  executor=executor, estimators=(estimator,), filter=ids,
                                  progress=False, table=False,
                                  tasks_per_worker=tasks_per_worker))  # fmt: skip
        wall, driver_cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    runs = s.done_runs + s.failed_runs
    per_pid: dict[int, list[float]] = {}
    for pid, rss in s.task_rss_mb:
        per_pid.setdefault(pid, []).append(rss)
    growth = {pid: round(v[-1] - v[0], 1) for pid, v in per_pid.items()}
    tasks_per_pid = {pid: len(v) for pid, v in per_pid.items()}
    return {"workers": workers, "executor": executor, "wall_s": wall, "runs": runs,
            "failed": s.failed_runs, "runs_per_min": 60.0 * runs / wall,
            "task_s_sum": sum(s.task_seconds), "task_cpu_s_sum": sum(s.task_cpu_s),
            "cpu_s_per_recording": sum(s.task_cpu_s) / max(len(ids), 1),
            "cpu_s_per_run": sum(s.task_cpu_s) / max(runs, 1), "driver_cpu_s": driver_cpu,
            "tasks": len(s.task_seconds), "tasks_per_worker_process": tasks_per_pid,
            "worker_peak_rss_mb": max(s.worker_peak_rss_mb.values(), default=0.0),
            "worker_rss_growth_first_to_last_task_mb": growth,
            "worker_peak_rss_series_mb": {pid: [round(x) for x in v] for pid, v in per_pid.items()},
            "n_worker_processes": len(s.worker_peak_rss_mb),
            "load_after": os.getloadavg()[0]}  # fmt: skip


def replicate(source: Path, n_logs: int, dest: Path) -> Path:
    """A results folder with ``n_logs`` runs: the finished runs of ``source`` (and their
    perception folders), copied under new container-folder names until there are enough."""
    runs = sorted(p.parent for p in source.glob("runs/*/*/*/*/DONE.json"))
    if not runs:
        raise SystemExit(f"{source}: no finished runs to time the report on")
    dest.mkdir(parents=True)
    shutil.copy(source / "batch.json", dest / "batch.json")
    k = 0
    while k < n_logs:
        for run in runs:
            if k >= n_logs:
                break
            rel = run.relative_to(source).parts  # runs, est, cfg, C, stem
            copy = k // len(runs)
            new_stem = rel[4] if copy == 0 else rel[4].replace("_l", f"_l{copy}", 1)
            target = dest.joinpath(*rel[:4], new_stem)
            shutil.copytree(run, target)
            psrc = source / "perception" / rel[1] / rel[3] / rel[4]
            ptgt = dest / "perception" / rel[1] / rel[3] / new_stem
            if psrc.is_dir() and not ptgt.exists():
                shutil.copytree(psrc, ptgt)
            k += 1
    return dest


def time_report(results: Path, out: Path, extra: tuple[str, ...] = ()) -> dict[str, float]:
    """``handover report`` in a fresh interpreter: wall time, CPU seconds (its own and its
    row processes'), peak RSS of the main process (VmHWM) and of its largest worker."""
    code = ("import resource, sys, time; t=time.perf_counter(); from replay.cli import main; "
            "rc=main(sys.argv[1:]); print('INSIDE', time.perf_counter()-t, file=sys.stderr); "
            "hwm=[l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]; "
            "print('HWM', hwm.split()[1], file=sys.stderr); "
            "print('CHILD', resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, "
            "file=sys.stderr); sys.exit(rc)")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code, "report", str(results), "--out", str(out),
                           "--no-progress", *extra], capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode:
        raise SystemExit(proc.stderr[-2000:])

    def field(name: str) -> float:
        return float(next(ln.split()[1] for ln in proc.stderr.splitlines()
                          if ln.startswith(name)))  # fmt: skip

    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return {"wall_s": wall, "inside_s": field("INSIDE"), "cpu_s": cpu,
            "peak_rss_mb": field("HWM") / 1024.0,
            "worker_peak_rss_mb": field("CHILD") / 1024.0,
            "load_after": os.getloadavg()[0]}  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, default=None, help="needed with --recordings > 0")
    ap.add_argument("--recordings", type=int, default=4, help="0: time the report only")
    ap.add_argument("--estimator", default="vision")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--ray", action="store_true", help="also on a local Ray instance")
    ap.add_argument("--tasks-per-worker", type=int, default=24,
                    help="a worker process is replaced after this many tasks")
    ap.add_argument("--report-from", type=Path, default=None, help="a finished results folder")
    ap.add_argument("--report-logs", type=int, default=224)
    ap.add_argument("--report-args", default="", help="extra report arguments, e.g. '--jobs 1'")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    args = ap.parse_args()
    doc: dict[str, object] = {"load_before": os.getloadavg()}
    if args.recordings and args.dataset is None:
        ap.error("--dataset is needed with --recordings > 0")
    ids = subset(args.dataset, args.recordings) if args.recordings else ()
    doc["recordings"] = list(ids)
    batches = []
    for w in args.workers if ids else []:
        batches.append(time_batch(args.dataset, ids, w, "local", args.estimator,
                                  args.tasks_per_worker))
        print(json.dumps(batches[-1]), flush=True)
    if args.ray and ids:
        batches.append(time_batch(args.dataset, ids, max(args.workers), "ray", args.estimator,
                                  args.tasks_per_worker))
        print(json.dumps(batches[-1]), flush=True)
    doc["batches"] = batches
    local = {b["workers"]: b for b in batches if b["executor"] == "local"}
    if 1 in local and 2 in local:
        doc["scaling_2_vs_1"] = local[2]["runs_per_min"] / local[1]["runs_per_min"]
    ray = [b for b in batches if b["executor"] == "ray"]
    if ray and max(args.workers) in local:
        doc["ray_overhead"] = ray[0]["wall_s"] / local[max(args.workers)]["wall_s"]
    best = local.get(max(args.workers))
    if best:
        per_recording_s = best["wall_s"] / len(ids)
        doc["extrapolated_112_min"] = 112 * per_recording_s / 60.0
        doc["extrapolated_112_min_2_free_cores"] = (
            112 * best["cpu_s_per_recording"] / min(2, max(args.workers)) / 60.0)
    if args.report_from is not None:
        tmp = Path(tempfile.mkdtemp(prefix="bench-report-"))
        try:
            res = replicate(args.report_from, args.report_logs, tmp / "res")
            shutil.rmtree(res / ".cache", ignore_errors=True)  # cold: no findings cached
            extra = tuple(args.report_args.split()) if args.report_args else ()
            doc["report"] = {"logs": args.report_logs,
                             **time_report(res, tmp / "report", extra)}  # fmt: skip
            print(json.dumps({"cold": doc["report"]}), flush=True)
            # warm: the findings cached by the first report, scores re-computed from the logs
            doc["report_warm"] = time_report(res, tmp / "report2", extra)
            print(json.dumps({"warm": doc["report_warm"]}), flush=True)
            # other parameters, warm: still re-scored from every log
            doc["report_warm_c"] = time_report(res, tmp / "report3", (*extra, "--c", "0.99"))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        print(json.dumps({"warm --c 0.99": doc["report_warm_c"]}), flush=True)
    doc["load_after"] = os.getloadavg()
    print(json.dumps({k: v for k, v in doc.items() if k != "batches"}, indent=1))
    if args.json:
        args.json.write_text(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
