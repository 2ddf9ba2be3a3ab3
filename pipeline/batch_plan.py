"""What a ``handover batch`` has to do: its configuration, the folder keys of its
perceptions and runs, the recordings it covers, which folders are finished, and the order
workers take its tasks in (:class:`TaskQueue`). Pure planning and the one folder writer
(:func:`install_folder`); running the tasks is ``pipeline.batch``.
"""

from __future__ import annotations

import collections
import dataclasses
import fnmatch
import json
import os
import re
import shutil
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from replay.dataset import RecordingPaths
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
    ``only_recording``: the batch has this one recording, so a one-row challenge CSV may be
    taken as its (``csv:FILE``; with more, rows are matched by id only).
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
    only_recording: bool = False  # the batch's one recording (a one-row CSV may be its)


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


LOG_NAMES: tuple[str, ...] = ("run.mcap", "run.rrd", "perception.mcap", "perception.rrd")
"""The log files a finished folder may hold (checked complete by :func:`is_finished`)."""


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The completion marker of a finished folder; None when it is missing or unreadable
    (not JSON, not an object, no ``status``): such a folder is not finished."""
    try:
        doc = json.loads((folder / MARKER).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("status"), str):
        return None
    return doc


def log_complete(path: Path) -> bool:
    """True when the ``.mcap``/``.rrd`` log at ``path`` ends in its footer (a cheap check:
    the last bytes, or the message heads of an ``.rrd``; no data is decoded)."""
    from replay.errors import LogReadError
    from replay.log.mcap_index import summary_start
    from replay.log.rrd_framing import complete_prefix

    try:
        if path.suffix == ".mcap":
            return summary_start(path) is not None
        return complete_prefix(path)[1]
    except (OSError, LogReadError):
        return False


def finished_marker(folder: Path) -> dict[str, Any] | None:
    """The completion marker of ``folder`` when the folder is finished, else None: a
    readable marker and, when its status is ``ok``, every file the marker lists, each log
    of them complete (:func:`log_complete`).

    A garbage marker or a truncated or missing log makes the folder unfinished, so a
    resumed batch does it again (:func:`install_folder` replaces the folder)."""
    marker = read_marker(folder)
    if marker is None or marker["status"] != "ok":
        return marker
    files = marker.get("files")
    names = [str(n) for n in files] if isinstance(files, list) else []
    if any(not (folder / n).is_file() for n in names):
        return None
    if all(log_complete(folder / n) for n in names if n in LOG_NAMES):
        return marker
    return None


def is_finished(folder: Path) -> bool:
    """True when ``folder`` is finished (:func:`finished_marker`)."""
    return finished_marker(folder) is not None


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

    def finished(key: str, pkey: str | None = None) -> bool:
        """``key`` is done: finished, not a failure to retry and, for a run, its perception
        (``pkey``) finished too (a run never outlives the estimates it came from)."""
        marker = finished_marker(out / key)
        if marker is None:
            return False
        if marker["status"] == "failed":
            return not cfg.retry_failed
        return pkey is None or is_finished(out / pkey)

    for rec in recs:
        missing = missing_inputs(rec)
        for est_name in cfg.estimators:
            pkey = perception_key(est_name, rec.recording_id)
            todo = [(c, run_key(est_name, c, rec.recording_id)) for c in configs]
            summary.planned_runs += len(todo)
            left = [(c, k) for c, k in todo if not finished(k, pkey)]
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
            if (finished_marker(out / pkey) or {}).get("status") == "ok":
                npz = (out / pkey / "estimates.npz").read_bytes()
            vision: bytes | None = None
            vkey = out / perception_key("vision", rec.recording_id)
            if est_name != "vision" and is_finished(vkey) and (vkey / "estimates.npz").exists():
                # offered to the estimator (csv:FILE builds on them instead of perceiving)
                vision = (vkey / "estimates.npz").read_bytes()
            tasks.append(Task(str(Path(cfg.dataset).resolve()), rec.recording_id, est_name,
                              pkey, tuple(left), cfg.seed, cfg.formats, npz, vision,
                              only_recording=len(recs) == 1))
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
