"""``handover batch``: perceive once per recording and estimator, simulate per configuration.

Results folder layout (everything a run needs to be re-scored lives in its folder)::

    RESULTS/
      batch.json                                   format version, dataset, seed (first run)
      perception/<estimator>/<C>/<stem>/           estimates.npz, perception.rrd/.mcap, DONE.json
      runs/<estimator>/<sg|nosg>/<C>/<stem>/       run.rrd, run.mcap, scores.json, DONE.json
      results.parquet, results.csv                 the table, rebuilt from the logs
      .cache/findings/runs/...json                 each run's findings, keyed by its logs'
                                                   digests (replay.results_table)
      .partial/                                    scratch (emptied at start; never read)

A folder is *finished* when its completion marker ``DONE.json`` exists; it is
written last, into a scratch folder that is then renamed into place, so a
results folder never holds a half-written file and a killed batch loses only
the tasks in flight. Failed runs are finished too (``DONE.json`` with
``status: failed`` and the one-line reason); ``--retry-failed`` runs them again.

Estimates come from the ``handover.estimators`` registry
(:func:`replay.estimator.load_estimator`): the built-ins ``vision``, ``oracle``,
``csv:FILE`` and ``npz:FILE``, and any estimator a user's package registers; each
estimator logs its own stages into the recording's ``perception.rrd/.mcap``.

The task function :func:`run_task` is the same for every executor: it works in
a private temp folder and returns the files' bytes, which only the driver
writes — so the local pool and a Ray cluster (shared filesystem or not) give
the same folders. Its temp folder is named for its owner,
``handover-batch-<host>-<pid>-<random>`` (:func:`scratch_prefix`), so the folders a
SIGKILLed worker never cleaned up are removed by :func:`sweep_stale_scratch` when
the next batch (driver and each task) starts on that host.

Example::

    from pipeline.batch import run_batch
    from pipeline.batch_plan import BatchConfig
    summary = run_batch(BatchConfig(dataset=Path("data/paper"), out=Path("out/paper")))
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import resource
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from pipeline.batch_plan import (
    BATCH_FORMAT,
    BATCH_FORMAT_VERSION,
    CONFIGURATIONS,
    MARKER,
    SAFE_GRASP_CHOICES,
    BatchConfig,
    BatchSummary,
    FolderResult,
    Task,
    TaskQueue,
    TaskResult,
    install_folder,
    plan_recordings,
    plan_tasks,
)
from replay import schema
from replay.dataset import RecordingPaths, annotation_for, atomic_write_bytes
from replay.errors import InputError


# -- pure helpers -----------------------------------------------------------------
def one_line(exc: BaseException) -> str:
    """The first line of an exception's message, prefixed by its type unless an InputError."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, InputError):
        return text or type(exc).__name__
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def check_estimators(names: Sequence[str], seed: int) -> None:
    """Load each named estimator once (``replay.estimator.load_estimator``): an unknown name,
    a missing CSV, a plug-in that does not import — InputError (one line) before any work."""
    from replay.estimator import EstimatorOptions, load_estimator

    for name in names:
        load_estimator(name, EstimatorOptions(seed=seed))


def estimate_to_dir(name: str, recording: Path, recording_id: str, out_dir: Path, seed: int,
                    formats: tuple[str, ...], vision_npz: Path | None = None,
                    only_recording: bool = False) -> Any:  # fmt: skip
    """Estimates (``replay.estimates.Estimates``) of one recording by the registered
    estimator ``name``, its stages logged into ``out_dir/perception.rrd/.mcap`` and the
    estimates saved as ``out_dir/estimates.npz``.

    The estimator is offered the vision baseline's estimates of the recording
    (``settings["vision_estimates"]``, asked only when needed: ``csv:FILE`` builds on
    them): ``vision_npz`` when a finished vision folder holds them, else perceived here
    without a log. Unless the batch has this ``only_recording``, ``csv:FILE`` matches its
    rows by id only: a one-row CSV would otherwise go to every recording whose id is unknown.
    """
    from replay.estimates import Estimates
    from replay.estimator import EstimatorOptions, load_estimator
    from replay.log import RunLog

    def vision_estimates(rec: str | Path) -> Estimates:
        if vision_npz is not None:
            return Estimates.load(vision_npz)
        return load_estimator("vision", EstimatorOptions(seed=seed)).estimate(rec, None)

    impl = load_estimator(name, EstimatorOptions(seed=seed, settings={
        "vision_estimates": vision_estimates, "csv_single_row": only_recording}))
    meta = {"source": impl.source, "estimator": name, "stage": "perception"}
    with RunLog(out_dir, stem="perception", recording_id=recording_id, metadata=meta,
                seed=seed, formats=formats) as log:  # fmt: skip
        est = impl.estimate(recording, log)
    if est.recording_id and est.recording_id != recording_id:
        raise InputError(f"--estimator {name}: estimates of {est.recording_id}, "
                         f"not of {recording_id}")  # fmt: skip
    est.save(out_dir / "estimates.npz")
    return est


# -- scratch folders of the task function ------------------------------------------
SCRATCH = "handover-batch-"
# what follows "handover-batch-<host>-" in a scratch folder's name: the pid, then
# tempfile's 8 random characters (never a "-", so no other host's tag can end up here)
_SCRATCH_TAIL = re.compile(r"([1-9][0-9]{0,9})-[a-z0-9_]{8}")


def host_tag(hostname: str | None = None) -> str:
    """``hostname`` (default: this host's) as it appears in scratch folder names: every
    character but ``A-Z a-z 0-9 . -`` replaced by ``_``, at most 63 characters."""
    name = socket.gethostname() if hostname is None else hostname
    return re.sub(r"[^A-Za-z0-9.-]", "_", name)[:63] or "_"


def scratch_prefix() -> str:
    """The name prefix of this process's scratch folders: ``handover-batch-<host>-<pid>-``."""
    return f"{SCRATCH}{host_tag()}-{os.getpid()}-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (OSError, OverflowError):  # PermissionError: another user's live process
        return True
    try:  # a zombie (killed, its parent gone and not reaped by PID 1) is dead for us
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[:1] not in (["Z"], ["X"])


def sweep_stale_scratch(temp_dir: str | Path | None = None, host: str | None = None
                        ) -> list[Path]:  # fmt: skip
    """Remove the scratch folders that killed :func:`run_task` processes of this host left
    in ``temp_dir`` (default: ``tempfile.gettempdir()``); returns the ones removed.

    Only folders named exactly ``handover-batch-<host_tag(host)>-<pid>-<random>`` whose
    pid is no running process (nor a zombie) are removed: another host's folders, a live
    or another user's process's, symlinks and the unnamed ``handover-batch-xxxxxxxx`` of
    older versions are kept. One listdir; a folder removed meanwhile by another sweep,
    or one that cannot be removed, is skipped silently.
    """
    base = Path(tempfile.gettempdir() if temp_dir is None else temp_dir)
    prefix = f"{SCRATCH}{host_tag(host)}-"
    removed: list[Path] = []
    try:
        entries = list(os.scandir(base))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        m = _SCRATCH_TAIL.fullmatch(entry.name, len(prefix))
        try:
            if m is None or not entry.is_dir(follow_symlinks=False) or _pid_alive(int(m[1])):
                continue
        except OSError:
            continue
        shutil.rmtree(entry.path, ignore_errors=True)
        if not os.path.lexists(entry.path):
            removed.append(Path(entry.path))
    return removed


# -- the task function (runs in a worker) -------------------------------------------
def _read_files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _finite(x: Any) -> Any:
    return x if not isinstance(x, float) or math.isfinite(x) else None


def _estimates_summary(est: Any) -> dict[str, Any]:
    keys = ("filling_class", "volume_ml", "width_top_m", "width_bottom_m", "width_max_m",
            "height_m", "container_mass_kg", "filling_mass_kg", "mass_kg")  # fmt: skip
    return {k: _finite(getattr(est, k)) for k in keys}


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cpu_s() -> float:
    """CPU seconds of this process and its threads so far (user + system)."""
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def simulate_to_dir(target: Any, estimates: Any, out: Path, safe_grasp: bool, seed: int,
                    formats: tuple[str, ...], extra_metadata: dict[str, Any]) -> dict[str, Any]:
    """Simulate one handover of a resolved target (``sim.commands.SimulateTarget``) from its
    estimates into ``out`` (run.rrd, run.mcap, scores.json), logged as ``handover simulate``
    logs it plus ``extra_metadata``; returns the scores document."""
    from replay.log import RunLog
    from sim.commands import run_metadata, scores_doc, write_scores_json
    from sim.episode import run_episode
    from sim.episode_state import EpisodeConfig

    cfg = EpisodeConfig(safe_grasp=safe_grasp, seed=int(seed), start_frame=target.start_frame,
                        effort_override=target.effort_override)  # fmt: skip
    metadata = {**run_metadata(cfg, estimates.source, "batch", target.true_mass_kg),
                **extra_metadata}  # fmt: skip
    with RunLog(out, stem="run", recording_id=target.recording_id, metadata=metadata,
                seed=int(seed), formats=formats) as log:  # fmt: skip
        result = run_episode(estimates, target.true_mass_kg, cfg, log)
    doc = scores_doc(target.recording_id, estimates.source, cfg, result)
    write_scores_json(out, doc)
    return doc


def run_task(task: Task) -> TaskResult:
    """Estimate one recording (unless given) and simulate each of its configurations.

    Works in a private temp folder (named for this host and process, the stale ones of
    killed workers on this host swept first) and returns every folder's files as bytes;
    never raises for a failing recording: the folder comes back ``failed`` with
    a one-line reason.
    """
    t0, c0 = time.perf_counter(), _cpu_s()
    folders: list[FolderResult] = []
    rec_path = Path(task.dataset_root) / task.recording_id
    sweep_stale_scratch()  # a Ray worker's host may not be the driver's
    with tempfile.TemporaryDirectory(prefix=scratch_prefix()) as tmp_name:
        tmp = Path(tmp_name)
        pdir = tmp / "perception"
        pdir.mkdir()
        try:
            if task.estimates_npz is None:
                vision = None
                if task.vision_npz is not None:
                    vision = tmp / "vision.npz"
                    vision.write_bytes(task.vision_npz)
                est = estimate_to_dir(task.estimator, rec_path, task.recording_id, pdir,
                                      task.seed, task.formats, vision,
                                      task.only_recording)  # fmt: skip
                folders.append(FolderResult(task.perception_key, "ok", "", _read_files(pdir),
                                            "perception"))  # fmt: skip
                if task.perceive_only:
                    return TaskResult(tuple(folders), time.perf_counter() - t0, _peak_rss_mb(),
                                      os.getpid(), _cpu_s() - c0)  # fmt: skip
            else:
                from replay.estimates import Estimates

                (pdir / "estimates.npz").write_bytes(task.estimates_npz)
                est = Estimates.load(pdir / "estimates.npz")
        except Exception as exc:  # one recording's failure never stops the batch
            reason = one_line(exc)
            folders.append(FolderResult(task.perception_key, "failed", reason, {}, "perception"))
            folders += [FolderResult(key, "failed", f"estimates failed: {reason}", {}, "run")
                        for _, key in task.runs]  # fmt: skip
            return TaskResult(tuple(folders), time.perf_counter() - t0, _peak_rss_mb(),
                              os.getpid(), _cpu_s() - c0)  # fmt: skip
        npz = pdir / "estimates.npz"
        for configuration, key in task.runs:
            rdir = tmp / configuration
            try:
                from sim.commands import resolve_inputs

                target, estimates = resolve_inputs(str(rec_path), str(npz))
                row = annotation_for(RecordingPaths(Path(task.dataset_root),
                                                    *task.recording_id.split("/", 1))) or {}
                meta = {
                    "batch": {"estimator": task.estimator, "configuration": configuration,
                              "seed": task.seed, "perception": task.perception_key,
                              "run": key},
                    "estimates": _estimates_summary(est),
                    "annotation": {k: _finite(v) for k, v in row.items()},
                }  # fmt: skip
                simulate_to_dir(target, estimates, rdir,
                                safe_grasp=CONFIGURATIONS[configuration],
                                seed=task.seed, formats=task.formats,
                                extra_metadata=meta)  # fmt: skip
                folders.append(FolderResult(key, "ok", "", _read_files(rdir), "run"))
            except Exception as exc:
                folders.append(FolderResult(key, "failed", one_line(exc), {}, "run"))
    return TaskResult(tuple(folders), time.perf_counter() - t0, _peak_rss_mb(), os.getpid(),
                      _cpu_s() - c0)


# -- the driver -------------------------------------------------------------------
def check_results_folder(out: Path, dataset: Path) -> dict[str, Any]:
    """Create or re-open a results folder; InputError when another version wrote it."""
    doc_path = out / "batch.json"
    if doc_path.exists():
        try:
            doc: dict[str, Any] = json.loads(doc_path.read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{doc_path}: unreadable ({one_line(exc)}); "
                             "use a new --out folder") from None
        if not isinstance(doc, dict):
            raise InputError(f"{doc_path}: a JSON {type(doc).__name__}, not the batch's object "
                             "(format, dataset, ...); restore it or use a new --out "
                             "folder")  # fmt: skip
        if doc.get("format") != BATCH_FORMAT or doc.get("format_version") != BATCH_FORMAT_VERSION \
                or doc.get("schema_version") != schema.SCHEMA_VERSION:
            raise InputError(
                f"{out}: results folder from another version (format "
                f"{doc.get('format')} {doc.get('format_version')}, log schema "
                f"{doc.get('schema_version')}; this is {BATCH_FORMAT} {BATCH_FORMAT_VERSION}, "
                f"schema {schema.SCHEMA_VERSION}); use a new --out folder"
            )
        return doc
    if out.exists() and any(p.name != ".partial" for p in out.iterdir()):
        raise InputError(f"{out}: not empty and not a batch results folder (no batch.json); "
                         "use a new --out folder")  # fmt: skip
    import replay

    doc = {"format": BATCH_FORMAT, "format_version": BATCH_FORMAT_VERSION,
           "schema_version": schema.SCHEMA_VERSION, "package_version": replay.__version__,
           "dataset": str(Path(dataset).resolve())}  # fmt: skip
    atomic_write_bytes(doc_path, (json.dumps(doc, indent=1) + "\n").encode())
    return doc


def run_batch(cfg: BatchConfig, executor: Any = None,
              on_result: Callable[[TaskResult], None] | None = None) -> BatchSummary:  # fmt: skip
    """Run (or continue) a batch; returns its summary. InputError for bad input.

    ``executor`` (default: from ``cfg``) maps :func:`run_task` over tasks,
    yielding results as they finish (see :mod:`pipeline.executors`).
    """
    t0 = time.perf_counter()
    from replay.files import output_dir

    output_dir(cfg.out, "--out")  # a file, or not creatable (/proc/x): one line, before work
    check_estimators(cfg.estimators, cfg.seed)
    if cfg.safe_grasp not in SAFE_GRASP_CHOICES:
        raise InputError(f"--safe-grasp {cfg.safe_grasp}: use on, off or both")
    if cfg.workers < 1:
        raise InputError(f"--workers {cfg.workers}: need at least 1")
    recs = plan_recordings(cfg.dataset, cfg.filter)
    out = Path(cfg.out)
    check_results_folder(out, cfg.dataset)
    scratch = out / ".partial"
    shutil.rmtree(scratch, ignore_errors=True)  # leftovers of a killed batch: never finished
    sweep_stale_scratch()  # and its local workers' temp folders
    summary = BatchSummary()
    tasks = plan_tasks(dataclasses.replace(cfg, out=out), recs, summary, scratch)
    # the costliest first (perception before re-simulations) keeps the workers busy at the end;
    # containers interleaved, so a partial batch already covers every container
    tasks.sort(key=lambda t: (t.estimates_npz is not None, t.recording_id.split("/")[-1],
                              t.recording_id, t.estimator))
    todo_runs = sum(len(t.runs) for t in tasks)
    ready = TaskQueue(tasks)
    bar = _progress(cfg, summary.planned_runs, summary.skipped_runs + summary.failed_runs)
    own = executor is None
    if tasks:
        if executor is None:
            from pipeline.executors import make_executor

            executor = make_executor(cfg.executor, cfg.workers, cfg.tasks_per_worker,
                                     cfg.address)  # fmt: skip
        try:
            for result in executor.map_queue(run_task, ready.pop):
                _install(out, scratch, result, summary, bar)
                ready.done(result)
                if on_result is not None:
                    on_result(result)
        finally:
            if own:
                executor.close()
    if bar is not None:
        bar.close()
    shutil.rmtree(scratch, ignore_errors=True)
    if cfg.table:
        from replay.results_table import write_results_table

        write_results_table(out)
    summary.wall_s = time.perf_counter() - t0
    stats = {**summary.as_dict(), "workers": cfg.workers, "executor": cfg.executor,
             "todo_runs": todo_runs}
    atomic_write_bytes(out / "batch_stats.json", (json.dumps(stats, indent=1) + "\n").encode())
    return summary


def _install(out: Path, scratch: Path, result: TaskResult, summary: BatchSummary,
             bar: Any) -> None:  # fmt: skip
    summary.task_seconds.append(result.seconds)
    summary.task_cpu_s.append(result.cpu_s)
    pid = result.pid
    summary.worker_peak_rss_mb[pid] = max(summary.worker_peak_rss_mb.get(pid, 0.0),
                                          result.peak_rss_mb)  # fmt: skip
    summary.task_rss_mb.append((pid, result.peak_rss_mb))
    # perception first: a run folder never exists without the estimates it came from
    for folder in sorted(result.folders, key=lambda f: f.kind != "perception"):
        install_folder(out, folder, scratch)
        if folder.kind != "run":
            continue
        if folder.status == "ok":
            summary.done_runs += 1
        else:
            summary.failed_runs += 1
            summary.failures.append((folder.key, folder.reason))
            if bar is not None:
                bar.write(f"failed: {folder.key}: {folder.reason}", file=sys.stderr)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(done=summary.done_runs + summary.skipped_runs,
                            failed=summary.failed_runs, refresh=False)  # fmt: skip


def _progress(cfg: BatchConfig, total: int, initial: int) -> Any:
    if not cfg.progress:
        return None
    from tqdm import tqdm

    bar = tqdm(total=total, initial=initial, desc="batch", unit="run", file=sys.stderr,
               dynamic_ncols=True, smoothing=0.1)  # fmt: skip
    bar.set_postfix(done=initial, failed=0)
    return bar


def iter_finished(out: Path, kind: str = "runs") -> Iterator[Path]:
    """Finished folders of one kind (``runs`` or ``perception``) in a results folder, sorted."""
    base = Path(out) / kind
    if not base.is_dir():
        return iter(())
    return iter(sorted(p.parent for p in base.glob(f"*/*/*/{MARKER}" if kind == "perception"
                                                    else f"*/*/*/*/{MARKER}")))
