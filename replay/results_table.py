"""The results table of a batch: one row per run, rebuilt from the logs on demand.

Reads only a results folder (``runs/<estimator>/<sg|nosg>/<C>/<stem>/`` with
``run.mcap``/``run.rrd`` and its ``DONE.json``, and the perception log beside
in ``perception/…``): scores are re-computed from the raw measurements
(:mod:`replay.rescore`, so other :class:`ScoreParameters` give another table
without re-simulating), findings come from :func:`replay.diagnose.diagnose`
over the run log merged with its perception log. Failed runs are rows too
(outcome ``failed`` and the reason). Nothing is cached, so the table never
drifts from the logs.

Example::

    from replay.results_table import build_rows, write_results_table
    rows = build_rows(Path("out/paper"))
    write_results_table(Path("out/paper"))   # results.parquet + results.csv
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from replay import schema
from replay.containers import CONTAINERS, filling_class, parse_ccm_name
from replay.dataset import atomic_write_bytes
from replay.episode_scores import ScoreParameters
from replay.errors import InputError
from replay.findings import KINDS, Finding
from replay.log import Episode, read_episode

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


def run_row(
    results: Path, folder: Path, params: ScoreParameters,
    perception_cache: dict[str, Any] | None = None,
) -> dict[str, Any]:  # fmt: skip
    """One table row from one finished run folder (see the module docstring)."""
    from replay.diagnose import DETECTORS
    from replay.rescore import rescore_episode
    from replay.thresholds import DEFAULT_THRESHOLDS

    results = Path(results)
    key = folder.relative_to(results).as_posix()
    row = _empty_row(results, key)
    marker = json.loads((folder / MARKER).read_text())
    if marker.get("status") != "ok":
        row.update(outcome="failed", reason=str(marker.get("reason", "")), executed=False,
                   n_findings=0, findings="")  # fmt: skip
        return row
    log = _log_path(folder)
    if log is None:
        raise InputError(f"{folder}: finished run without run.mcap or run.rrd; "
                         "delete the folder and run the batch again")  # fmt: skip
    ep = read_episode(log)
    _check_version(ep)
    meta = ep.metadata
    parts = key.split("/")  # runs/<estimator>/<config>/<C>/<stem> -> perception/<estimator>/..
    pkey = "/".join(["perception", parts[1], *parts[3:]])
    pfolder = results / pkey
    cache = perception_cache if perception_cache is not None else {}
    if pkey not in cache:
        plog = next((pfolder / n for n in ("perception.mcap", "perception.rrd")
                     if (pfolder / n).is_file()), None)  # fmt: skip
        cache.clear()  # the two configurations of a recording are adjacent: keep one
        cache[pkey] = read_episode(plog) if plog is not None else None
    perception = cache[pkey]
    r = rescore_episode(ep, params)
    merged = merge_episodes(ep, perception)
    findings: list[Finding] = []
    for name, detect in DETECTORS.items():
        if name in PERCEPTION_ONLY and perception is not None:
            # they read perception entities only: once per recording, not per configuration
            key_f = f"{pkey}#{name}"
            if key_f not in cache:
                cache[key_f] = detect(perception, DEFAULT_THRESHOLDS)
            findings += cache[key_f]
        else:
            findings += detect(merged, DEFAULT_THRESHOLDS)
    findings.sort(key=lambda f: (f.frame_start, f.kind))  # as replay.diagnose.diagnose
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
    for f in findings:
        col = f"finding_{f.kind}"
        if row[col] is None or f.frame_start < row[col]:
            row[col] = f.frame_start
    row["_measurements"] = r.measurements  # not a column: for parameter sweeps
    row["n_findings"] = len(findings)
    row["findings"] = "; ".join(f"{f.kind}@{f.frame_start}" for f in findings)
    for name in ("run.rrd", "run.mcap"):
        row[name.replace(".", "_")] = f"{key}/{name}" if (folder / name).is_file() else None
    for name in ("perception.rrd", "perception.mcap"):
        row[name.replace(".", "_")] = f"{pkey}/{name}" if (pfolder / name).is_file() else None
    viewable = row["run_rrd"] or row["run_mcap"]
    if findings:
        first = min(findings, key=lambda f: (f.frame_start, f.kind))
        row["first_finding_kind"], row["first_finding_frame"] = first.kind, first.frame_start
        row["view_command"] = f"handover view {results / viewable} --frame {first.frame_start}"
    else:
        row["view_command"] = f"handover view {results / viewable}"
    return row


def build_rows(results: Path, params: ScoreParameters | None = None,
               progress: bool = False) -> list[dict[str, Any]]:  # fmt: skip
    """Every row of a results folder (sorted by run key); InputError when it is not one."""
    results = Path(results)
    if not (results / "batch.json").is_file():
        raise InputError(f"{results}: not a batch results folder (no batch.json); "
                         "write one with 'handover batch DATASET --out DIR'")  # fmt: skip
    check_batch_version(results)
    folders = list(iter_run_folders(results))
    if not folders:
        raise InputError(f"{results}: no finished runs yet; run 'handover batch' first")
    params = params or ScoreParameters()
    cache: dict[str, Any] = {}
    # the configurations of one recording one after the other: its perception log is read once
    def recording_first(i: int) -> tuple[str, ...]:
        est, cfg, container, stem = folders[i].parts[-4:]
        return est, container, stem, cfg

    order: Any = sorted(range(len(folders)), key=recording_first)
    if progress and len(folders) > 1:
        import sys

        from tqdm import tqdm

        order = tqdm(order, desc="results", unit="run", file=sys.stderr, leave=False)
    rows: list[dict[str, Any] | None] = [None] * len(folders)
    for i in order:
        rows[i] = run_row(results, folders[i], params, cache)
    return [r for r in rows if r is not None]


def check_batch_version(results: Path) -> None:
    """InputError when ``batch.json`` was written by another version of the batch format."""
    doc_path = Path(results) / "batch.json"
    try:
        doc = json.loads(doc_path.read_text())
    except (OSError, ValueError):
        raise InputError(f"{doc_path}: unreadable; not a results folder of this version") from None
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
