"""Read a ``.rrd`` written by :class:`replay.log.rerun_sink.RerunSink` into an Episode.

Uses ``rerun.chunk.RrdReader`` (public API only): a complete file opens as
the lazy store (its footer's manifest lets the filters skip chunks, so
images are never decoded unless asked for). A file Rerun will not open so
(writer killed: no footer, the last message cut off) has its complete
messages found by :mod:`replay.log.rrd_framing`, the one module that knows
the file layout, copied to a temporary file and streamed. Values come from the exact components
(``Scalars``, ``Handover:values``, ``Handover:json``, text and blobs).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
from rerun.chunk import RrdReader

from replay.errors import LogReadError
from replay.log.encoding import entity_from_json, event_from_text, value_from_json
from replay.log.keys import ENTITY_COMPONENT, JSON_COMPONENT, VALUES_COMPONENT
from replay.log.read_common import Rows, build_channel, check_header, read_hint, select
from replay.log.rrd_framing import complete_prefix
from replay.log_contents import Channel, Episode
from replay.schema import HEAVY_KINDS, META_RUN, Entity, Kind, Timeline

_ROW_ID = "rerun.controls.RowId"
_CODECS = {int(rr.VideoCodec.AV1.value): "av1", int(rr.VideoCodec.H264.value): "h264"}

COMPONENT_OF_KIND: dict[Kind, tuple[str, ...]] = {
    Kind.VECTOR: ("Scalars:scalars",),
    Kind.TEXT: ("TextLog:text",),
    Kind.EVENT: ("TextLog:text", "TextLog:level"),
    Kind.RECORD: ("TextDocument:text",),
    Kind.VIDEO: ("VideoStream:sample",),
    Kind.IMAGE: ("EncodedImage:blob",),
    Kind.MESH: (JSON_COMPONENT,),
    Kind.CALIBRATION: (JSON_COMPONENT,),
}


LIGHT_COMPONENTS = {c for kind, names in COMPONENT_OF_KIND.items() if kind not in HEAVY_KINDS
                    for c in names} | {VALUES_COMPONENT, ENTITY_COMPONENT,
                                       "VideoStream:codec"}  # fmt: skip
HEAVY_COMPONENTS = {c for kind in HEAVY_KINDS for c in COMPONENT_OF_KIND[kind]}


@contextlib.contextmanager
def _prefix_file(path: Path, n_bytes: int) -> Iterator[Path]:
    fd, tmp = tempfile.mkstemp(suffix=".rrd")
    try:
        with os.fdopen(fd, "wb") as out, path.open("rb") as src:
            remaining = n_bytes
            while remaining:
                block = src.read(min(remaining, 1 << 22))
                if not block:
                    break
                out.write(block)
                remaining -= len(block)
        yield Path(tmp)
    finally:
        os.unlink(tmp)


def read_rrd(
    path: Path, wanted: set[str] | None, include_heavy: bool, allow_truncated: bool,
    exclude: frozenset[str] = frozenset(),
) -> Episode:
    """See :func:`replay.log.read.read_episode`."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            stream = RrdReader(path).store().stream()  # the footer's manifest: complete
    except Exception as exc:  # noqa: BLE001 - killed writer, legacy or corrupt: see below
        return _read_incomplete(path, wanted, include_heavy, allow_truncated, exc, exclude)
    return _read(path, stream, wanted, include_heavy, truncated=False, exclude=exclude)


def _read_incomplete(
    path: Path, wanted: set[str] | None, include_heavy: bool, allow_truncated: bool,
    error: Exception, exclude: frozenset[str] = frozenset(),
) -> Episode:
    """A file Rerun would not open as complete: a killed writer's (no footer, maybe a cut
    message) or a corrupt one (framing, or a footer Rerun refused)."""
    complete, footer = complete_prefix(path)
    if footer:
        msg = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise LogReadError(f"{path}: corrupt .rrd ({msg[:200]})") from None
    if not allow_truncated:
        raise LogReadError(f"{path}: truncated .rrd (no footer: the writer was killed?); "
                           f"{read_hint()}")  # fmt: skip
    with _prefix_file(path, complete) as tmp:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                stream = RrdReader(tmp).stream()
        except Exception as exc:  # noqa: BLE001 - sound framing, but no store begun in it
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise LogReadError(f"{path}: truncated .rrd with no complete run metadata; nothing "
                               f"readable was written before the writer died ({msg[:120]})"
                               ) from None  # fmt: skip
        return _read(path, stream, wanted, include_heavy, truncated=True, exclude=exclude)


def _read(
    path: Path,
    source_stream: Any,
    wanted: set[str] | None,
    include_heavy: bool,
    truncated: bool,
    exclude: frozenset[str] = frozenset(),
) -> Episode:
    try:
        # One pass: exact-value components only (heavy blobs only when they may be wanted),
        # restricted to the wanted paths (+ meta/run) when given.
        if wanted is None:
            components = LIGHT_COMPONENTS | (HEAVY_COMPONENTS if include_heavy else set())
            source_stream = source_stream.filter(components=sorted(components))
        else:  # a path filter alone is cheaper than splitting chunks by component
            paths = sorted(wanted | {META_RUN.path})
            source_stream = source_stream.filter(content=["/" + p for p in paths])
        static_batches: list[Any] = []
        temporal: list[Any] = []
        for chunk in source_stream:
            (static_batches if chunk.is_static else temporal).append(chunk)
        entities, rows, info = _static([c.to_record_batch() for c in static_batches])
        meta = build_channel(META_RUN, rows.get(META_RUN.path) or Rows())
        if not len(meta):
            if truncated:
                raise LogReadError(f"{path}: truncated .rrd with no complete run metadata; "
                                   "nothing readable was written before the writer died")
            raise LogReadError(f"{path}: a Rerun file but not a handover run log (no meta/run)")
        metadata = meta.values[-1]
        check_header(path, metadata)
        chosen = select(entities, wanted, include_heavy, exclude)
        for e in chosen:
            rows.setdefault(e.path, Rows())
        selected = {e.path for e in chosen if e.timeline is not Timeline.STATIC}
        by_path: dict[str, list[pa.RecordBatch]] = {}
        for chunk in temporal:
            path_ = chunk.entity_path.lstrip("/")
            if path_ in selected:
                by_path.setdefault(path_, []).append(chunk.to_record_batch())
        counter = 0
        for path_, batches in by_path.items():
            for rb in _merged(batches):
                counter = _rows(entities[path_], rb, rows[path_], counter)
    except LogReadError:
        raise
    except Exception as exc:  # noqa: BLE001 - any decoder failure is a corrupt file
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise LogReadError(f"{path}: corrupt .rrd ({msg[:200]})") from None
    channels: dict[str, Channel] = {
        e.path: build_channel(e, rows[e.path], info.get(e.path)) for e in chosen
    }
    return Episode(path, "rrd", dict(metadata), channels, truncated)


def _merged(batches: list[pa.RecordBatch]) -> list[pa.RecordBatch]:
    """The chunks of one entity as few record batches as their columns allow (one, unless
    the columns changed along the way), so each is decoded in one pass."""
    if len(batches) == 1:
        return batches
    try:
        return [pa.concat_batches(batches)]
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        pass
    runs: list[tuple[pa.Schema, list[pa.RecordBatch]]] = []
    for rb in batches:  # consecutive runs with the same columns (and column metadata)
        columns = rb.schema.remove_metadata()
        if runs and columns.equals(runs[-1][0], check_metadata=True):
            runs[-1][1].append(rb)
        else:
            runs.append((columns, [rb]))
    out: list[pa.RecordBatch] = []
    for _, run in runs:
        try:
            out.append(run[0] if len(run) == 1 else pa.concat_batches(run))
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            out.extend(run)
    return out


def _components(kind: Kind) -> tuple[str, ...]:
    return COMPONENT_OF_KIND.get(kind, (VALUES_COMPONENT,))


def _col(rb: pa.RecordBatch, name: str) -> Any:
    idx = rb.schema.get_field_index(name)
    return None if idx < 0 else rb.column(idx)


def _static(
    batches: list[pa.RecordBatch],
) -> tuple[dict[str, Entity], dict[str, Rows], dict[str, dict[str, str]]]:
    entities: dict[str, Entity] = {}
    for rb in batches:
        col = _col(rb, ENTITY_COMPONENT)
        if col is not None:
            for item in col.to_pylist():
                if item:
                    e = entity_from_json(item[0])
                    entities[e.path] = e
    rows: dict[str, Rows] = {}
    info: dict[str, dict[str, str]] = {}
    counter = 0
    for rb in batches:
        path = rb.schema.metadata.get(b"rerun:entity_path", b"").decode().lstrip("/")
        found = entities.get(path)
        if found is None:
            continue
        e = found
        codec = _col(rb, "VideoStream:codec")
        if codec is not None and e.kind is Kind.VIDEO:
            info[path] = {"codec": _CODECS.get(codec.to_pylist()[-1][0], "unknown")}
        if e.kind is Kind.VIDEO or not any(
            _col(rb, c) is not None for c in _components(e.kind)
        ):
            continue
        counter = _rows(e, rb, rows.setdefault(path, Rows()), counter, static=True)
    return entities, rows, info


def _rows(entity: Entity, rb: pa.RecordBatch, out: Rows, counter: int,
          static: bool = False) -> int:  # fmt: skip
    """Add the rows of one record batch to ``out``; returns the running row counter."""
    n = int(rb.num_rows)
    if static:
        times = np.zeros(n, dtype=np.int64)
        frames = np.zeros(n, dtype=np.int64)
    else:
        times = rb.column("sim_time").cast(pa.int64()).to_numpy()
        frames = rb.column("frame").to_numpy()
    order = np.arange(counter, counter + n, dtype=np.int64)
    values, keep = _decode(entity, rb)
    if keep is not None:
        times, frames, order = times[keep], frames[keep], order[keep]
    out.add(times, frames, order, values)
    return counter + n


def _list_parts(col: Any) -> tuple[np.ndarray, Any]:
    if isinstance(col, pa.ChunkedArray):
        col = col.combine_chunks()
    offsets = col.offsets.to_numpy()
    return offsets, col.values


def _decode(entity: Entity, rb: pa.RecordBatch) -> tuple[Any, np.ndarray | None]:
    """Values of one batch and the mask of rows that hold one (None: all)."""
    kind = entity.kind
    names = _components(kind)
    col = _col(rb, names[0])
    n = rb.num_rows
    if col is None:
        return [], np.zeros(n, dtype=bool)
    if kind in (Kind.TEXT, Kind.RECORD, Kind.EVENT, Kind.MESH, Kind.CALIBRATION):
        items = col.to_pylist()
        keep = np.array([bool(t) for t in items], dtype=bool)
        texts = [t[0] for t in items if t]
        if kind is Kind.TEXT:
            return texts, keep
        if kind is Kind.EVENT:
            lv = _col(rb, "TextLog:level")
            levels = [x[0] for x in lv.to_pylist() if x] if lv is not None else ["info"] * len(
                texts)  # fmt: skip
            return [event_from_text(t, v.lower()) for t, v in zip(texts, levels, strict=True)], keep
        return [value_from_json(kind, t) for t in texts], keep
    offsets, inner = _list_parts(col)
    lengths = np.diff(offsets)
    keep = lengths > 0
    if kind in (Kind.VIDEO, Kind.IMAGE):
        blob_off = inner.offsets.to_numpy()
        data = inner.values.to_numpy(zero_copy_only=False)
        starts = offsets[:-1][keep]
        return [data[blob_off[j] : blob_off[j + 1]].tobytes() for j in starts.tolist()], keep
    flat = inner.to_numpy(zero_copy_only=False).astype(np.float64, copy=False)
    if kind in (Kind.VECTOR, Kind.POSE, Kind.BOX2D):
        width = int(lengths[0]) if n else 0
        if n and keep.all() and (lengths == width).all():  # contiguous: one reshape
            return flat[offsets[0] : offsets[-1]].reshape(n, width), None
        return [flat[a:b].copy() for a, b in zip(offsets[:-1], offsets[1:], strict=True)
                if b > a], keep  # fmt: skip
    cols = {Kind.POLYGON2D: 2, Kind.POSES: 7, Kind.BOXES3D: 10}.get(kind, 3)
    return [flat[a:b].reshape(-1, cols).copy()
            for a, b in zip(offsets[:-1].tolist(), offsets[1:].tolist(), strict=True)], None
