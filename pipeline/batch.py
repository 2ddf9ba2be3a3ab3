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
the same folders.

Example::

    from pipeline.batch import BatchConfig, run_batch
    summary = run_batch(BatchConfig(dataset=Path("data/paper"), out=Path("out/paper")))
"""

from __future__ import annotations

import collections
import dataclasses
import fnmatch
import json
import math
import os
import re
import resource
import shutil
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from replay import schema
from replay.dataset import RecordingPaths, annotation_for, atomic_write_bytes
from replay.errors import InputError

BATCH_FORMAT = "handover-batch"
BATCH_FORMAT_VERSION = 1
MARKER = "DONE.json"
CONFIGURATIONS: dict[str, bool] = {"sg": True, "nosg": False}  # name -> safe grasp
SAFE_GRASP_CHOICES: dict[str, tuple[str, ...]] = {
    "on": ("sg",), "off": ("nosg",), "both": ("sg", "nosg"),
}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class BatchConfig:
    """Everything ``handover batch`` was asked (see :func:`run_batch`)."""

    dataset: Path
    out: Path
    workers: int = 1
    executor: str = "local"  # "local" | "ray"
    address: str | None = None  # Ray cluster address (None: start a local instance)
    estimators: tuple[str, ...] = ("vision",)
    safe_grasp: str = "both"  # on | off | both
    seed: int = 0
    filter: tuple[str, ...] = ()  # globs over recording ids, e.g. "C1/*" or "*/s0_*" (any)
    tasks_per_worker: int = 24  # a worker process is replaced after this many tasks (8 recordings)
    retry_failed: bool = False
    formats: tuple[str, ...] = ("rrd", "mcap")
    progress: bool = True
    table: bool = True  # rebuild the results table at the end


@dataclasses.dataclass(frozen=True)
class Task:
    """One unit of work: the estimates of one recording by one estimator, then its runs.

    ``estimates_npz`` holds finished estimates (perception is skipped) or None;
    ``vision_npz`` the vision baseline's finished estimates of the recording (offered to
    other estimators) or None; ``runs`` pairs each configuration to simulate with its
    folder key. With ``perceive_only`` the task stops after the estimates (its runs come
    back failed only when the estimates fail): the batch then queues one task per run.
    """

    dataset_root: str
    recording_id: str
    estimator: str
    perception_key: str
    runs: tuple[tuple[str, str], ...]
    seed: int
    formats: tuple[str, ...]
    estimates_npz: bytes | None = None
    vision_npz: bytes | None = None
    perceive_only: bool = False  # estimate only; ``runs`` are named to fail with it


@dataclasses.dataclass(frozen=True)
class FolderResult:
    """One finished folder: its key (relative path), status, reason and files."""

    key: str
    status: str  # "ok" | "failed"
    reason: str
    files: dict[str, bytes]
    kind: str  # "perception" | "run"


@dataclasses.dataclass(frozen=True)
class TaskResult:
    """What a worker returns: the folders, wall and CPU seconds, the worker's peak RSS."""

    folders: tuple[FolderResult, ...]
    seconds: float
    peak_rss_mb: float
    pid: int
    cpu_s: float = 0.0


@dataclasses.dataclass
class BatchSummary:
    """Counts and timings of one ``run_batch`` call."""

    planned_runs: int = 0
    skipped_runs: int = 0
    done_runs: int = 0
    failed_runs: int = 0
    input_failures: list[str] = dataclasses.field(default_factory=list)
    failures: list[tuple[str, str]] = dataclasses.field(default_factory=list)
    wall_s: float = 0.0
    task_seconds: list[float] = dataclasses.field(default_factory=list)
    task_cpu_s: list[float] = dataclasses.field(default_factory=list)
    worker_peak_rss_mb: dict[int, float] = dataclasses.field(default_factory=dict)
    task_rss_mb: list[tuple[int, float]] = dataclasses.field(default_factory=list)
    """(worker pid, its peak RSS after the task) per task, in the order they finished."""

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {**dataclasses.asdict(self), "failures": [list(f) for f in self.failures]}


# -- pure helpers -----------------------------------------------------------------
def one_line(exc: BaseException) -> str:
    """The first line of an exception's message, prefixed by its type unless an InputError."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, InputError):
        return text or type(exc).__name__
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def estimator_dir(name: str) -> str:
    """The folder name of an estimator's runs inside a results folder: the name, with a
    file argument's stem (``csv:teams/BIT.csv`` → ``csv-BIT``, ``npz:FILE``) or any other
    argument made a safe folder name (``mine:a/b`` → ``mine-a_b``).

    >>> estimator_dir("csv:teams/BIT.csv"), estimator_dir("vision"), estimator_dir("toy:1.5")
    ('csv-BIT', 'vision', 'toy-1.5')
    """
    base, sep, argument = name.partition(":")
    if not sep:
        return name
    if base in ("csv", "npz"):
        argument = Path(argument).stem
    return f"{base}-" + re.sub(r"[^A-Za-z0-9._-]+", "_", argument)


def check_estimators(names: Sequence[str], seed: int) -> None:
    """Load each named estimator once (``replay.estimator.load_estimator``): an unknown name,
    a missing CSV, a plug-in that does not import — InputError (one line) before any work."""
    from replay.estimator import EstimatorOptions, load_estimator

    for name in names:
        load_estimator(name, EstimatorOptions(seed=seed))


def estimate_to_dir(name: str, recording: Path, recording_id: str, out_dir: Path, seed: int,
                    formats: tuple[str, ...], vision_npz: Path | None = None) -> Any:  # fmt: skip
    """Estimates (``replay.estimates.Estimates``) of one recording by the registered
    estimator ``name``, its stages logged into ``out_dir/perception.rrd/.mcap`` and the
    estimates saved as ``out_dir/estimates.npz``.

    The estimator is offered the vision baseline's estimates of the recording
    (``settings["vision_estimates"]``, asked only when needed: ``csv:FILE`` builds on
    them): ``vision_npz`` when a finished vision folder holds them, else perceived here
    without a log.
    """
    from replay.estimates import Estimates
    from replay.estimator import EstimatorOptions, load_estimator
    from replay.log import RunLog

    def vision_estimates(rec: str | Path) -> Estimates:
        if vision_npz is not None:
            return Estimates.load(vision_npz)
        return load_estimator("vision", EstimatorOptions(seed=seed)).estimate(rec, None)

    impl = load_estimator(name, EstimatorOptions(seed=seed,
                                                 settings={"vision_estimates": vision_estimates}))
    meta = {"source": impl.source, "estimator": name, "stage": "perception"}
    with RunLog(out_dir, stem="perception", recording_id=recording_id, metadata=meta,
                seed=seed, formats=formats) as log:  # fmt: skip
        est = impl.estimate(recording, log)
    if est.recording_id and est.recording_id != recording_id:
        raise InputError(f"--estimator {name}: estimates of {est.recording_id}, "
                         f"not of {recording_id}")  # fmt: skip
    est.save(out_dir / "estimates.npz")
    return est


def perception_key(estimator: str, recording_id: str) -> str:
    """Folder key of the estimates of ``recording_id`` by ``estimator``."""
    return f"perception/{estimator_dir(estimator)}/{recording_id}"


def run_key(estimator: str, configuration: str, recording_id: str) -> str:
    """Folder key of one simulation run."""
    return f"runs/{estimator_dir(estimator)}/{configuration}/{recording_id}"


def missing_inputs(rec: RecordingPaths) -> str | None:
    """One line naming the first missing file of a recording (a view, a calibration), or
    None when both views are there."""
    for cam in (1, 2):
        if not rec.video(cam).exists():
            return f"{rec.recording_id}: view {cam} video {rec.video(cam)} is missing"
        if not rec.calibration(cam).exists() and not rec.calibration_json(cam).exists():
            return f"{rec.recording_id}: view {cam} calibration {rec.calibration(cam)} is missing"
    return None


def _recordings_with_views(root: Path) -> list[RecordingPaths]:
    """Every recording with at least one view (view 1 or view 2) under ``root``."""
    found: dict[tuple[str, str], RecordingPaths] = {}
    for cam in (1, 2):
        for mp4 in sorted(Path(root).glob(f"*/rgb/*_c{cam}.mp4")):
            stem = mp4.name[: -len(f"_c{cam}.mp4")]
            key = (mp4.parent.parent.name, stem)
            found.setdefault(key, RecordingPaths(Path(root), *key))
    return [found[k] for k in sorted(found)]


def plan_recordings(dataset: Path, patterns: Sequence[str] | str | None
                    ) -> list[RecordingPaths]:  # fmt: skip
    """The recordings of a batch (sorted ids) matching any of the globs; InputError when
    none."""
    if not Path(dataset).is_dir():
        raise InputError(f"{dataset}: dataset folder not found")
    recs = _recordings_with_views(dataset)
    if not recs:
        raise InputError(f"{dataset}: no recordings found (expected <container>/rgb/*_c1.mp4); "
                         "generate some with 'handover synth --paper --out DIR'")  # fmt: skip
    pats = [patterns] if isinstance(patterns, str) else list(patterns or ())
    if pats:
        recs = [r for r in recs if any(fnmatch.fnmatch(r.recording_id, p) for p in pats)]
        if not recs:
            raise InputError(f"{dataset}: no recording id matches --filter {' '.join(pats)}")
    return recs


def is_finished(folder: Path) -> bool:
    """True when ``folder`` holds its completion marker."""
    return (folder / MARKER).is_file()


def read_marker(folder: Path) -> dict[str, Any]:
    """The completion marker of a finished folder."""
    doc: dict[str, Any] = json.loads((folder / MARKER).read_text())
    return doc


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

    Works in a private temp folder and returns every folder's files as bytes;
    never raises for a failing recording: the folder comes back ``failed`` with
    a one-line reason.
    """
    t0, c0 = time.perf_counter(), _cpu_s()
    folders: list[FolderResult] = []
    rec_path = Path(task.dataset_root) / task.recording_id
    with tempfile.TemporaryDirectory(prefix="handover-batch-") as tmp_name:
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
                                      task.seed, task.formats, vision)  # fmt: skip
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


def install_folder(out: Path, result: FolderResult, scratch: Path) -> None:
    """Write one finished folder: files into scratch, the marker last, then one rename."""
    final = out / result.key
    work = scratch / uuid.uuid4().hex
    work.mkdir(parents=True)
    for name, data in result.files.items():
        (work / name).write_bytes(data)
    marker = {"status": result.status, "reason": result.reason, "kind": result.kind,
              "key": result.key, "files": sorted(result.files)}  # fmt: skip
    with (work / MARKER).open("w") as f:
        json.dump(marker, f, indent=1)
        f.flush()
        os.fsync(f.fileno())
    final.parent.mkdir(parents=True, exist_ok=True)
    if final.exists():  # an older failed attempt (--retry-failed) or a marker-less leftover
        shutil.rmtree(final)
    os.replace(work, final)


def plan_tasks(cfg: BatchConfig, recs: Sequence[RecordingPaths], summary: BatchSummary,
               scratch: Path) -> list[Task]:  # fmt: skip
    """The tasks still to do; recordings with a missing view are recorded failed at once."""
    configs = SAFE_GRASP_CHOICES[cfg.safe_grasp]
    out = cfg.out
    tasks: list[Task] = []

    def finished(key: str) -> bool:
        folder = out / key
        if not is_finished(folder):
            return False
        return not (cfg.retry_failed and read_marker(folder).get("status") == "failed")

    for rec in recs:
        missing = missing_inputs(rec)
        for est_name in cfg.estimators:
            pkey = perception_key(est_name, rec.recording_id)
            todo = [(c, run_key(est_name, c, rec.recording_id)) for c in configs]
            summary.planned_runs += len(todo)
            left = [(c, k) for c, k in todo if not finished(k)]
            summary.skipped_runs += len(todo) - len(left)
            if not left:
                continue
            if missing is not None:
                install_folder(out, FolderResult(pkey, "failed", missing, {}, "perception"),
                               scratch)  # fmt: skip
                for _, key in left:
                    install_folder(out, FolderResult(key, "failed", missing, {}, "run"), scratch)
                summary.failed_runs += len(left)
                summary.failures += [(k, missing) for _, k in left]
                summary.input_failures.append(missing)
                continue
            npz: bytes | None = None
            if finished(pkey) and read_marker(out / pkey).get("status") == "ok":
                npz = (out / pkey / "estimates.npz").read_bytes()
            vision: bytes | None = None
            vkey = out / perception_key("vision", rec.recording_id)
            if est_name != "vision" and is_finished(vkey) and (vkey / "estimates.npz").exists():
                # offered to the estimator (csv:FILE builds on them instead of perceiving)
                vision = (vkey / "estimates.npz").read_bytes()
            tasks.append(Task(str(Path(cfg.dataset).resolve()), rec.recording_id, est_name,
                              pkey, tuple(left), cfg.seed, cfg.formats, npz, vision))
    return tasks


class TaskQueue:
    """The tasks of a batch in the order workers should take them.

    A recording to perceive is first one ``perceive_only`` task; when its estimates
    are in (:meth:`done`), its simulations — one task per configuration — go to the
    front, ahead of the next perception: each recording is finished soon after it
    starts, and the batch ends on small tasks that spread over the workers.
    Recordings with finished estimates are one task per configuration from the start.

    >>> q = TaskQueue([Task("ds", "C1/a", "oracle", "perception/oracle/C1/a",
    ...                     (("sg", "runs/oracle/sg/C1/a"),), 0, ())])
    >>> t = q.pop(); t.perceive_only, q.pop()
    (True, None)
    """

    def __init__(self, tasks: Sequence[Task]) -> None:
        self._ready: collections.deque[Task] = collections.deque()
        self._waiting: dict[str, Task] = {}  # perception key -> its task (runs to follow)
        for t in tasks:
            if t.estimates_npz is None and t.runs:
                self._ready.append(dataclasses.replace(t, perceive_only=True))
            else:
                self._ready.extend(self._per_run(t, t.estimates_npz))

    @staticmethod
    def _per_run(task: Task, npz: bytes | None) -> list[Task]:
        return [dataclasses.replace(task, runs=(run,), estimates_npz=npz, vision_npz=None,
                                    perceive_only=False) for run in task.runs]  # fmt: skip

    def pop(self) -> Task | None:
        """The next task to start, or None when none is ready."""
        if self._ready:
            task = self._ready.popleft()
            if task.perceive_only:
                self._waiting[task.perception_key] = task
            return task
        return None

    def done(self, result: TaskResult) -> None:
        """Queue the simulations of a recording whose estimates ``result`` brings."""
        for folder in result.folders:
            task = self._waiting.pop(folder.key, None) if folder.kind == "perception" else None
            if task is not None and folder.status == "ok":
                self._ready.extendleft(reversed(self._per_run(task,
                                                              folder.files["estimates.npz"])))

    def __len__(self) -> int:
        return len(self._ready)


def run_batch(cfg: BatchConfig, executor: Any = None,
              on_result: Callable[[TaskResult], None] | None = None) -> BatchSummary:  # fmt: skip
    """Run (or continue) a batch; returns its summary. InputError for bad input.

    ``executor`` (default: from ``cfg``) maps :func:`run_task` over tasks,
    yielding results as they finish (see :mod:`pipeline.executors`).
    """
    t0 = time.perf_counter()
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
