"""Derived logs: new scores or diagnosis findings on the timelines of the source run.

A derived log is an ordinary run log (``.rrd`` + ``.mcap``) with the source's
recording id, a run id ``<source run id>-<what>``, the source metadata plus
``derived_from`` / ``derived_by`` / the parameters, and only the derived
entities: :data:`replay.schema.SCORES` rows at the source SCORES row's
sim time (``rescore``), or ``finding`` events on :data:`replay.schema.EVENTS`
at each finding's first frame (``diagnose``). Open it next to the source
(``handover view SOURCE DERIVED``) to see both on the same timelines.

Example::

    write_rescore_log(result, params, Path("derived"))   # derived/<stem>-rescored.{rrd,mcap}
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from replay import schema
from replay.findings import Finding
from replay.log import Episode, RunLog
from replay.rescore import RescoreResult
from replay.scoring import ScoreParameters

_RESERVED = ("schema_version", "run_id", "recording_id", "package_version", "git_commit", "seed")


def ns_to_step(t_ns: int) -> int:
    """The physics step whose sim time is ``t_ns`` (inverse of :func:`schema.step_to_ns`)."""
    return (int(t_ns) * schema.PHYSICS_RATE_HZ) // schema.NS_PER_S


def _metadata(source_meta: dict[str, Any], source: Path, by: str, extra: dict[str, Any]
              ) -> dict[str, Any]:
    meta = {k: v for k, v in source_meta.items() if k not in _RESERVED}
    meta.update({"derived_from": str(source), "derived_by": by,
                 "source_run_id": source_meta.get("run_id", ""), **extra})
    return meta


def _open(out_dir: Path, stem: str, source_meta: dict[str, Any], meta: dict[str, Any],
          what: str, formats: Sequence[str]) -> RunLog:
    run_id = f"{source_meta.get('run_id') or stem}-{what}"
    seed = source_meta.get("seed")
    return RunLog(out_dir, stem=f"{stem}-{what}", recording_id=str(
        source_meta.get("recording_id", "")), metadata=meta,
        seed=int(seed) if isinstance(seed, int) else None, formats=tuple(formats), run_id=run_id)


def write_rescore_log(
    result: RescoreResult, params: ScoreParameters, out_dir: Path,
    source_meta: dict[str, Any] | None = None, formats: Sequence[str] = ("rrd", "mcap"),
    stem: str | None = None,
) -> list[Path]:
    """Write the new scores of one log as a derived log ``<stem>-rescored`` (stem: the
    source's file stem unless given); returns the files written."""
    src = dict(source_meta or {"recording_id": result.recording_id, "run_id": result.run_id})
    meta = _metadata(src, result.path, "rescore",
                     {"rescore_parameters": dataclasses.asdict(params)})
    with _open(out_dir, stem or result.path.stem, src, meta, "rescored", formats) as log:
        log.log(schema.SCORES, result.scores.as_array(), step=ns_to_step(result.t_ns))
        return list(log.paths.values())


def write_findings_log(
    source: Path, findings: Sequence[Finding], out_dir: Path, source_meta: dict[str, Any],
    formats: Sequence[str] = ("rrd", "mcap"), stem: str | None = None,
) -> list[Path]:
    """Write diagnosis findings as ``finding`` events on the source's timelines, to
    ``<stem>-diagnosis`` (stem: the source's file stem unless given)."""
    meta = _metadata(source_meta, source, "diagnose", {"n_findings": len(findings)})
    with _open(out_dir, stem or source.stem, source_meta, meta, "diagnosis", formats) as log:
        for f in sorted(findings, key=lambda x: (x.frame_start, x.kind)):
            d = f.as_dict()
            log.event("finding", frame=f.frame_start, level=f.severity, kind=f.kind,
                      frame_start=f.frame_start, frame_end=f.frame_end, summary=f.summary,
                      evidence=d["evidence"])
        return list(log.paths.values())


def write_light_copy(ep: Episode, out_dir: Path, stem: str,
                     formats: Sequence[str] = ("mcap",)) -> list[Path]:
    """Re-log every non-heavy channel of ``ep`` (no video, no images) with its own
    frames and sim times — e.g. a small golden MCAP of a full run."""
    meta = {k: v for k, v in ep.metadata.items() if k not in _RESERVED}
    seed = ep.metadata.get("seed")
    with RunLog(out_dir, stem=stem, recording_id=str(ep.metadata.get("recording_id", "")),
                metadata=meta, seed=int(seed) if isinstance(seed, int) else None,
                formats=tuple(formats), run_id=str(ep.metadata.get("run_id") or stem)) as log:
        rows: list[tuple[int, int, int, schema.Entity, int, Any]] = []
        for order, (path, ch) in enumerate(sorted(ep.channels.items())):
            entity = ch.entity
            if path == schema.META_RUN.path or entity.kind in schema.HEAVY_KINDS:
                continue
            if entity.timeline is schema.Timeline.STATIC:
                log.log_static(entity, ch.values[-1])
                continue
            for i, (f, t, v) in enumerate(zip(ch.frames, ch.times_ns, ch.values, strict=True)):
                rows.append((int(t), order, i, entity, int(f), v))
        rows.sort(key=lambda r: r[:3])  # in sim-time order, as a live run logs them
        for t, _, _, entity, f, v in rows:
            if entity.timeline is schema.Timeline.FRAME:
                log.log(entity, v, frame=f)
            else:
                log.log(entity, v, step=ns_to_step(t))
        return list(log.paths.values())
