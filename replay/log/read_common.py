"""What both readers share: rows collected into channels, header checks, entity selection,
the truncation hint."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay import schema
from replay.errors import LogReadError
from replay.log.validate import is_fixed_shape, row_shape
from replay.log_contents import Channel
from replay.schema import HEAVY_KINDS, Entity, Kind, Timeline


def read_hint() -> str:
    """What to do with a truncated file."""
    return ("--allow-truncated (every command that reads logs) or "
            "read_episode(..., allow_truncated=True) reads its complete prefix")  # fmt: skip


def check_header(path: Path, header: Mapping[str, Any]) -> None:
    """LogReadError unless ``header`` has a schema_version of our major."""
    version = str(header.get("schema_version", ""))
    if not version:
        raise LogReadError(f"{path}: not a handover run log (no schema_version in its metadata)")
    ours = schema.SCHEMA_VERSION.split(".")[0]
    if version.split(".")[0] != ours:
        raise LogReadError(
            f"{path}: log schema version {version} is not readable by this version "
            f"(reads {ours}.x); use the handover release that wrote it"
        )


def select(
    entities: Mapping[str, Entity], wanted: set[str] | None, include_heavy: bool,
    exclude: frozenset[str] = frozenset(),
) -> list[Entity]:
    """Entities to read, sorted by path: the named ones, else all but heavy (unless asked),
    less those in ``exclude``."""
    if wanted is not None:
        chosen = [e for p, e in entities.items() if p in wanted and p not in exclude]
    else:
        chosen = [e for e in entities.values() if (include_heavy or e.kind not in HEAVY_KINDS)
                  and e.path not in exclude]  # fmt: skip
    return sorted(chosen, key=lambda e: e.path)


@dataclasses.dataclass
class Rows:
    """Rows of one entity as a reader collects them, in parts (columnar)."""

    times: list[NDArray[np.int64]] = dataclasses.field(default_factory=list)
    frames: list[NDArray[np.int64]] = dataclasses.field(default_factory=list)
    order: list[NDArray[np.int64]] = dataclasses.field(default_factory=list)
    values: list[Any] = dataclasses.field(default_factory=list)  # ndarray (n, ...) or list

    def add(self, times: Any, frames: Any, order: Any, values: Any) -> None:
        """Append a part: equal-length times (ns), frames, tie-break order keys and values."""
        self.times.append(np.asarray(times, dtype=np.int64))
        self.frames.append(np.asarray(frames, dtype=np.int64))
        self.order.append(np.asarray(order, dtype=np.int64))
        self.values.append(values)


def build_channel(entity: Entity, rows: Rows, info: Mapping[str, str] | None = None) -> Channel:
    """A :class:`Channel` from collected rows, sorted by (time, order)."""
    n = sum(len(t) for t in rows.times)
    times = np.concatenate(rows.times) if rows.times else np.zeros(0, np.int64)
    frames = np.concatenate(rows.frames) if rows.frames else np.zeros(0, np.int64)
    order = np.concatenate(rows.order) if rows.order else np.zeros(0, np.int64)
    idx = np.lexsort((order, times))
    stack = entity.kind in (Kind.VECTOR, Kind.POSE, Kind.BOX2D) or (
        entity.kind in (Kind.POINTS3D, Kind.KEYPOINTS3D, Kind.POINTS2D, Kind.POLYGON2D,
                        Kind.POSES, Kind.BOXES3D) and is_fixed_shape(entity)
    )  # fmt: skip
    values: Any
    if stack and None in row_shape(entity):  # a VECTOR without field names: any length
        flat_rows = [np.asarray(r, dtype=np.float64) for part in rows.values for r in part]
        ordered = [flat_rows[i] for i in idx.tolist()]
        same = len({len(r) for r in ordered}) <= 1
        values = np.stack(ordered) if ordered and same else ordered
    elif stack:
        shape = tuple(x for x in row_shape(entity) if x is not None)
        parts = [np.asarray(v, dtype=np.float64).reshape(-1, *shape) if len(v) else
                 np.zeros((0, *shape)) for v in rows.values]  # fmt: skip
        values = np.concatenate(parts)[idx] if parts else np.zeros((0, *shape), np.float64)
    else:
        flat = [v for part in rows.values for v in part]
        values = [flat[i] for i in idx.tolist()]
    times, frames = times[idx], frames[idx]
    if entity.timeline is Timeline.STATIC and n > 1:  # last write wins
        frames, times, values = frames[-1:], times[-1:], values[-1:]
    return Channel(entity, frames, times, values, dict(info or {}))
