"""The results table of a batch: one row per run, rebuilt from the logs on demand.

Reads only a results folder (``runs/<estimator>/<sg|nosg>/<C>/<stem>/`` with
``run.mcap``/``run.rrd`` and its ``DONE.json``, and the perception log beside
in ``perception/…``): scores are re-computed from the raw measurements
(:mod:`replay.rescore`, so other :class:`ScoreParameters` give another table
without re-simulating), findings come from :func:`replay.diagnose.diagnose`
over the run log merged with its perception log. Failed runs are rows too
(outcome ``failed`` and the reason). The table never drifts from the logs:
scores are re-computed from them every time, and the findings of a run are
cached (``.cache/findings/``) under the SHA-256 of its run and perception logs,
of this package's code and of the thresholds, so a changed log, detector or
threshold is diagnosed again.

Example::

    from replay.results_table import build_rows, write_results_table
    rows = build_rows(Path("out/paper"))
    write_results_table(Path("out/paper"))   # results.parquet + results.csv
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import math
import os
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from replay import schema
from replay.containers import CONTAINERS, filling_class, parse_ccm_name
from replay.dataset import atomic_write_bytes
from replay.episode_scores import ScoreParameters
from replay.errors import InputError, LogReadError
from replay.findings import KINDS, Finding
from replay.log import Episode, read_episode
from replay.log.read_common import read_hint

MARKER = "DONE.json"
PERCEPTION_ONLY: tuple[str, ...] = ("wrong_object", "hand_pose")
"""Detectors of :data:`replay.diagnose.DETECTORS` that read perception entities only."""
CONFIG_LABELS: dict[str, str] = {"sg": "SG", "nosg": "No-SG"}
SCORE_FIELDS: tuple[tuple[str, str], ...] = (
    ("psi_h", "human_safety_1"), ("psi_f", "object_safety_1"),
    ("psi_f_meas", "object_safety_measured_1"), ("delta", "delivery_1"),
    ("delta_m", "mass_bias_1"),
)  # fmt: skip
EST_KEYS: tuple[tuple[str, str], ...] = (
    ("est_filling", "filling_class"), ("est_capacity_ml", "volume_ml"),
    ("est_width_top_m", "width_top_m"), ("est_width_bottom_m", "width_bottom_m"),
    ("est_height_m", "height_m"), ("est_container_mass_kg", "container_mass_kg"),
    ("est_filling_mass_kg", "filling_mass_kg"), ("est_mass_kg", "mass_kg"),
)  # fmt: skip
TRUE_KEYS: tuple[tuple[str, str], ...] = (
    ("true_capacity_ml", "capacity_ml"), ("true_width_top_m", "width_top_m"),
    ("true_width_bottom_m", "width_bottom_m"), ("true_height_m", "height_m"),
    ("true_container_mass_kg", "container_mass_kg"), ("true_filling_mass_kg", "filling_mass_kg"),
    ("true_mass_kg", "mass_kg"),
)  # fmt: skip
COLUMNS: tuple[str, ...] = (
    "run", "recording_id", "container_id", "filling", "filling_type", "filling_level",
    "scenario", "case", "transparent", "estimator", "configuration", "seed", "outcome", "reason",
    "executed", *(c for c, _ in SCORE_FIELDS), "live_scores_match",
    *(c for c, _ in EST_KEYS), "true_filling", *(c for c, _ in TRUE_KEYS),
    "n_findings", "findings", "first_finding_kind", "first_finding_frame",
    *(f"finding_{k}" for k in KINDS),
    "run_rrd", "run_mcap", "perception_rrd", "perception_mcap", "view_command",
)  # fmt: skip
"""Columns in order; ``finding_<kind>`` holds the first frame of that kind (None if absent)."""


def iter_run_folders(results: Path) -> Iterator[Path]:
    """Every finished run folder (with its marker) of a results folder, sorted."""
    base = Path(results) / "runs"
    if not base.is_dir():
        return iter(())
    return iter(sorted(p.parent for p in base.glob(f"*/*/*/*/{MARKER}")))


def _num(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def _none_nan(x: float) -> float | None:
    return None if isinstance(x, float) and math.isnan(x) else x


def merge_episodes(run: Episode, perception: Episode | None) -> Episode:
    """The run's episode with the perception log's channels added (run wins on a clash)."""
    if perception is None:
        return run
    return dataclasses.replace(run, channels={**perception.channels, **run.channels})


def _recording_columns(recording_id: str) -> dict[str, Any]:
    container = recording_id.split("/")[0]
    spec = CONTAINERS.get(container)
    row: dict[str, Any] = {"recording_id": recording_id, "container_id": container,
                           "transparent": spec.transparent if spec else None}  # fmt: skip
    try:
        name = parse_ccm_name(recording_id.split("/")[-1])
        row.update(filling=filling_class(name.filling_type, name.filling_level),
                   filling_type=name.filling_type, filling_level=name.filling_level,
                   scenario=name.scenario + 1 if name.scenario in (0, 1) else name.scenario)
    except (ValueError, AttributeError):
        row.update(filling=None, filling_type=None, filling_level=None, scenario=None)
    return row


def _empty_row(results: Path, key: str) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    parts = key.split("/")  # runs/<estimator>/<config>/<C>/<stem>
    row.update(run=key, estimator=parts[1], configuration=CONFIG_LABELS.get(parts[2], parts[2]))
    row.update(_recording_columns("/".join(parts[3:5])))
    row.update({f"finding_{k}": None for k in KINDS})
    return row


def _check_version(ep: Episode) -> None:
    version = ep.metadata.get("schema_version")
    if version != schema.SCHEMA_VERSION:
        raise InputError(f"{ep.path}: log schema {version}, this version reads "
                         f"{schema.SCHEMA_VERSION}; results folder from another version: "
                         "re-run the batch into a new --out folder")  # fmt: skip


def _log_path(folder: Path) -> Path | None:
    for name in ("run.mcap", "run.rrd"):
        if (folder / name).is_file():
            return folder / name
    return None


# -- the findings cache -------------------------------------------------------------
CACHE_DIR = ".cache/findings"
"""Where each run's findings are kept, under the results folder (one JSON per run)."""
CACHE_FORMAT = 1
_SOURCES: tuple[str, ...] = ("*.py", "log/*.py")  # the replay modules findings depend on


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """SHA-256 over the source of the ``replay`` package (its modules and its log readers,
    not the report): any change to a detector or a reader invalidates the cache."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256(f"{CACHE_FORMAT}:{schema.SCHEMA_VERSION}".encode())
    for pattern in _SOURCES:
        for path in sorted(root.glob(pattern)):
            h.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    with Path(path).open("rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _thresholds_digest(th: Any) -> str:
    return hashlib.sha256(json.dumps(dataclasses.asdict(th), sort_keys=True).encode()
                          ).hexdigest()  # fmt: skip


def cache_path(results: Path, key: str) -> Path:
    """The findings cache file of run ``key`` (``runs/<est>/<cfg>/<C>/<stem>``)."""
    return Path(results) / CACHE_DIR / f"{key}.json"


def cache_key(run_log: Path, perception_log: Path | None, th: Any,
              perception_digest: str | None = None) -> dict[str, Any]:  # fmt: skip
    """What a run's findings depend on: the content digests of its two logs, the code
    and the thresholds (``perception_digest``: the perception log's, when known already).
    A cached entry is used only when all of it is equal."""
    if perception_log is not None and perception_digest is None:
        perception_digest = file_digest(perception_log)
    return {"format": CACHE_FORMAT, "code": code_digest(), "thresholds": _thresholds_digest(th),
            "run_log": [run_log.name, file_digest(run_log)],
            "perception_log": (None if perception_log is None else
                               [perception_log.name, perception_digest])}  # fmt: skip


def _read_cache(path: Path, key: dict[str, Any]) -> list[tuple[str, int]] | None:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("key") != key:
        return None
    try:
        return [(str(k), int(f)) for k, f in doc["findings"]]
    except (KeyError, TypeError, ValueError):
        return None


def _write_cache(results: Path, path: Path, key: dict[str, Any],
                 findings: list[tuple[str, int]]) -> None:  # fmt: skip
    """Atomically, through the cache's scratch folder (a killed writer leaves no
    half-written entry, only a temp file there); a results folder that is not writable
    simply keeps no cache."""
    doc = {"key": key, "findings": [list(f) for f in findings]}
    scratch = Path(results) / CACHE_DIR / ".partial"
    try:
        scratch.mkdir(parents=True, exist_ok=True)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = scratch / f"cache-{uuid.uuid4().hex}.tmp"
        tmp.write_text(json.dumps(doc))
        os.replace(tmp, path)
    except OSError:
        pass


# -- rows ----------------------------------------------------------------------------
def _perception_log(pfolder: Path) -> Path | None:
    return next((pfolder / n for n in ("perception.mcap", "perception.rrd")
                 if (pfolder / n).is_file()), None)  # fmt: skip


class _Recording:
    """The perception side of one recording (and estimator), read at most once and only
    when a run's findings are not cached: its episode and perception-only findings."""

    def __init__(self, log: Path | None) -> None:
        self.log = log
        self._digest: str | None = None
        self._episode: Episode | None = None
        self._findings: dict[str, list[Finding]] = {}

    def digest(self) -> str | None:
        """SHA-256 of the perception log (hashed once for all the recording's runs)."""
        if self.log is not None and self._digest is None:
            self._digest = file_digest(self.log)
        return self._digest

    def episode(self) -> Episode | None:
        if self.log is not None and self._episode is None:
            self._episode = read_episode(self.log)
        return self._episode

    def findings(self, name: str, detect: Any, th: Any) -> list[Finding]:
        # perception-only detectors: once per recording, not once per configuration
        if name not in self._findings:
            self._findings[name] = detect(self.episode(), th)
        return self._findings[name]


def _diagnose(ep: Episode, rec: _Recording) -> list[tuple[str, int]]:
    from replay.diagnose import DETECTORS
    from replay.thresholds import DEFAULT_THRESHOLDS

    perception = rec.episode()
    merged = merge_episodes(ep, perception)
    findings: list[Finding] = []
    for name, detect in DETECTORS.items():
        if name in PERCEPTION_ONLY and perception is not None:
            findings += rec.findings(name, detect, DEFAULT_THRESHOLDS)
        else:
            findings += detect(merged, DEFAULT_THRESHOLDS)
    findings.sort(key=lambda f: (f.frame_start, f.kind))  # as replay.diagnose.diagnose
    return [(f.kind, int(f.frame_start)) for f in findings]


def run_row(
    results: Path, folder: Path, params: ScoreParameters,
    recording: _Recording | None = None, use_cache: bool = True,
) -> dict[str, Any]:  # fmt: skip
    """One table row from one finished run folder (see the module docstring).

    Scores are always re-computed from the run log (its rescore entities only when its
    findings are cached; the whole log, read once, when they are not). A broken folder
    (unreadable ``DONE.json``, truncated or corrupt log) is an InputError naming the file
    and saying to delete the folder and resume the batch: a report silently missing runs
    would give wrong means and counts.
    """
    results = Path(results)
    key = folder.relative_to(results).as_posix()
    row = _empty_row(results, key)
    try:
        marker = json.loads((folder / MARKER).read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        what = exc.msg if isinstance(exc, json.JSONDecodeError) else type(exc).__name__
        raise InputError(f"{folder / MARKER}: unreadable completion marker ({what}); "
                         f"{redo_advice(results, folder)}") from None
    if not isinstance(marker, dict) or not isinstance(marker.get("status"), str):
        raise InputError(f"{folder / MARKER}: not a completion marker (no status); "
                         f"{redo_advice(results, folder)}")  # fmt: skip
    try:
        return _run_row(results, folder, key, row, marker, params, recording, use_cache)
    except LogReadError as exc:
        text = str(exc).replace(f"; {read_hint()}", "")
        pfolder = results / _perception_key(key)
        bad = pfolder if text.startswith(str(pfolder)) else folder
        raise InputError(f"{text}; {redo_advice(results, bad)}") from None


def redo_advice(results: Path, folder: Path) -> str:
    """What to do with a broken finished folder of a results folder: delete it and resume
    the batch (which then does it again, and the runs that came from it)."""
    try:
        dataset = json.loads((Path(results) / "batch.json").read_text()).get("dataset")
    except (OSError, ValueError, AttributeError):
        dataset = None
    return (f"delete {folder} and run 'handover batch {dataset or 'DATASET'} --out {results}' "
            "again to redo it")


def _perception_key(key: str) -> str:
    """``runs/<estimator>/<config>/<C>/<stem>`` -> ``perception/<estimator>/<C>/<stem>``."""
    parts = key.split("/")
    return "/".join(["perception", parts[1], *parts[3:]])


def _run_row(
    results: Path, folder: Path, key: str, row: dict[str, Any], marker: dict[str, Any],
    params: ScoreParameters, recording: _Recording | None, use_cache: bool,
) -> dict[str, Any]:  # fmt: skip
    """:func:`run_row` once the marker is read (raises LogReadError for a broken log)."""
    from replay.rescore import NEEDED, read_for_rescore, rescore_episode
    from replay.thresholds import DEFAULT_THRESHOLDS

    if marker.get("status") != "ok":
        row.update(outcome="failed", reason=str(marker.get("reason", "")), executed=False,
                   n_findings=0, findings="")  # fmt: skip
        return row
    log = _log_path(folder)
    if log is None:
        raise InputError(f"{folder}: finished run without run.mcap or run.rrd; "
                         f"{redo_advice(results, folder)}")  # fmt: skip
    pkey = _perception_key(key)
    pfolder = results / pkey
    rec = recording if recording is not None else _Recording(_perception_log(pfolder))
    findings: list[tuple[str, int]] | None = None
    ckey: dict[str, Any] = {}
    if use_cache:
        ckey = cache_key(log, rec.log, DEFAULT_THRESHOLDS, rec.digest())
        findings = _read_cache(cache_path(results, key), ckey)
    if findings is None:
        from replay.diagnose import NOT_READ

        ep = read_episode(log, exclude=NOT_READ - set(NEEDED))
        _check_version(ep)
        findings = _diagnose(ep, rec)
        if use_cache:
            _write_cache(results, cache_path(results, key), ckey, findings)
    else:
        ep = read_for_rescore(log)
        _check_version(ep)
    meta = ep.metadata
    r = rescore_episode(ep, params)
    est: dict[str, Any] = meta["estimates"] if isinstance(meta.get("estimates"), dict) else {}
    ann: dict[str, Any] = meta["annotation"] if isinstance(meta.get("annotation"), dict) else {}
    row.update(
        seed=meta.get("seed"), outcome=r.outcome, reason="",
        executed=bool(r.measurements.executed), case=ann.get("case") or None,
        live_scores_match=r.matches_live if r.live is not None else None,
        true_filling=(filling_class(str(ann["filling_type"]), _num(ann.get("filling_level")))
                      if ann.get("filling_type") else row["filling"]),
    )  # fmt: skip
    for col, name in SCORE_FIELDS:
        row[col] = _none_nan(float(getattr(r.scores, name)))
    for col, name in EST_KEYS:
        v = est.get(name)
        row[col] = v if isinstance(v, str) else _none_nan(_num(v))
    for col, name in TRUE_KEYS:
        row[col] = _none_nan(_num(ann.get(name)))
    if row["true_mass_kg"] is None:
        row["true_mass_kg"] = _none_nan(r.measurements.true_mass_kg)
    if row["est_mass_kg"] is None:
        row["est_mass_kg"] = _none_nan(r.measurements.estimated_mass_kg)
    for kind, frame in findings:
        col = f"finding_{kind}"
        if row[col] is None or frame < row[col]:
            row[col] = frame
    row["_measurements"] = r.measurements  # not a column: for parameter sweeps
    row["n_findings"] = len(findings)
    row["findings"] = "; ".join(f"{kind}@{frame}" for kind, frame in findings)
    for name in ("run.rrd", "run.mcap"):
        row[name.replace(".", "_")] = f"{key}/{name}" if (folder / name).is_file() else None
    for name in ("perception.rrd", "perception.mcap"):
        row[name.replace(".", "_")] = f"{pkey}/{name}" if (pfolder / name).is_file() else None
    viewable = row["run_rrd"] or row["run_mcap"]
    if findings:
        first_kind, first_frame = min(findings, key=lambda f: (f[1], f[0]))
        row["first_finding_kind"], row["first_finding_frame"] = first_kind, first_frame
        row["view_command"] = f"handover view {results / viewable} --frame {first_frame}"
    else:
        row["view_command"] = f"handover view {results / viewable}"
    return row


@dataclasses.dataclass(frozen=True)
class _Unit:
    """The runs of one recording and estimator (both configurations): one unit of work."""

    results: str
    perception_key: str
    folders: tuple[str, ...]
    params: ScoreParameters
    use_cache: bool


def _unit_rows(unit: _Unit) -> list[dict[str, Any]]:
    results = Path(unit.results)
    rec = _Recording(_perception_log(results / unit.perception_key))
    return [run_row(results, results / f, unit.params, rec, unit.use_cache)
            for f in unit.folders]  # fmt: skip


def _units(results: Path, folders: list[Path], params: ScoreParameters, use_cache: bool
           ) -> list[_Unit]:  # fmt: skip
    by: dict[str, list[str]] = {}
    for folder in folders:
        est, _cfg, container, stem = folder.parts[-4:]
        by.setdefault(f"perception/{est}/{container}/{stem}", []).append(
            folder.relative_to(results).as_posix())
    return [_Unit(str(results), pkey, tuple(sorted(keys)), params, use_cache)
            for pkey, keys in sorted(by.items())]  # fmt: skip


MIN_UNITS_FOR_POOL = 8
"""With ``jobs`` left to the default, fewer recordings than this are read in-process."""


def default_jobs() -> int:
    """Processes for building rows: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def build_rows(results: Path, params: ScoreParameters | None = None,
               progress: bool = False, jobs: int | None = None,
               use_cache: bool = True) -> list[dict[str, Any]]:  # fmt: skip
    """Every row of a results folder (sorted by run key); InputError when it is not one.

    The runs of one recording are one unit (its perception log is read at most once);
    units are spread over ``jobs`` processes (default: the usable CPUs, from
    :data:`MIN_UNITS_FOR_POOL` recordings on) and gathered in order, so the rows do not
    depend on ``jobs``. With ``use_cache`` each run's findings
    are kept in ``RESULTS/.cache/findings/`` keyed by the content digests of its logs,
    the code and the thresholds (a changed log is diagnosed again); scores are
    re-computed from the logs every time.
    """
    results = Path(results)
    if not (results / "batch.json").is_file():
        raise InputError(f"{results}: not a batch results folder (no batch.json); "
                         "write one with 'handover batch DATASET --out DIR'")  # fmt: skip
    check_batch_version(results)
    folders = list(iter_run_folders(results))
    if not folders:
        raise InputError(f"{results}: no finished runs yet; run 'handover batch' first")
    units = _units(results, folders, params or ScoreParameters(), use_cache)
    if jobs is None:  # a pool's start-up (~1 s) only pays off over a few recordings
        jobs = default_jobs() if len(units) >= MIN_UNITS_FOR_POOL else 1
    jobs = min(max(1, int(jobs)), len(units))
    bar = None
    if progress and len(folders) > 1:
        import sys

        from tqdm import tqdm

        bar = tqdm(total=len(folders), desc="results", unit="run", file=sys.stderr, leave=False)
    by_key: dict[str, dict[str, Any]] = {}
    pool = None
    try:
        if jobs > 1:
            import multiprocessing

            # spawn: the caller may have threads (a batch's driver); workers import replay only
            pool = multiprocessing.get_context("spawn").Pool(jobs)
            parts: Iterator[list[dict[str, Any]]] = pool.imap(_unit_rows, units, chunksize=1)
        else:
            parts = map(_unit_rows, units)
        for unit_rows in parts:
            for row in unit_rows:
                by_key[row["run"]] = row
            if bar is not None:
                bar.update(len(unit_rows))
    finally:
        if pool is not None:
            pool.close()
            pool.join()
        if bar is not None:
            bar.close()
    return [by_key[k] for k in sorted(by_key)]


def check_batch_version(results: Path) -> None:
    """InputError when ``batch.json`` was written by another version of the batch format."""
    doc_path = Path(results) / "batch.json"
    try:
        doc = json.loads(doc_path.read_text())
    except (OSError, ValueError):
        raise InputError(f"{doc_path}: unreadable; not a results folder of this version") from None
    if not isinstance(doc, dict):
        raise InputError(f"{doc_path}: a JSON {type(doc).__name__}, not the batch's object "
                         "(format, dataset, ...); restore it or re-run the batch into a new "
                         "--out folder")  # fmt: skip
    if doc.get("format") != "handover-batch" or doc.get("format_version") != 1 \
            or doc.get("schema_version") != schema.SCHEMA_VERSION:
        raise InputError(f"{results}: results folder from another version (format "
                         f"{doc.get('format_version')}, schema {doc.get('schema_version')}); "
                         "re-run the batch into a new --out folder")  # fmt: skip


def to_arrow(rows: list[dict[str, Any]]) -> Any:
    """The rows as a ``pyarrow.Table`` with the columns of :data:`COLUMNS` in order."""
    import pyarrow as pa

    return pa.Table.from_pylist([{c: r.get(c) for c in COLUMNS} for r in rows])


def write_results_table(
    results: Path, params: ScoreParameters | None = None, out_dir: Path | None = None,
    rows: list[dict[str, Any]] | None = None,
) -> list[dict[str, Any]]:  # fmt: skip
    """Rebuild the table from the logs and write ``results.parquet`` and ``results.csv``
    (atomically) into ``out_dir`` (default: the results folder); returns the rows."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    rows = build_rows(results, params) if rows is None else rows
    table = to_arrow(rows)
    dest = Path(out_dir) if out_dir is not None else Path(results)
    buf = io.BytesIO()
    pq.write_table(table, buf)
    atomic_write_bytes(dest / "results.parquet", buf.getvalue())
    cbuf = io.BytesIO()
    pcsv.write_csv(table, cbuf)
    atomic_write_bytes(dest / "results.csv", cbuf.getvalue())
    return rows
