"""Value checks per :class:`replay.schema.Kind`, applied at the logging API.

:func:`normalize` turns what a caller logs into the one canonical value the
sinks write (float64 arrays of the documented shape, a
:class:`~replay.calibration.CameraCalibration` with float64 arrays, ...) or raises
:class:`SchemaError` naming the entity.

>>> from replay import schema
>>> normalize(schema.ROBOT_JOINTS, [0, 1, 2, 3, 4, 5]).dtype
dtype('float64')
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay.calibration import CameraCalibration
from replay.errors import SchemaError
from replay.schema import Entity, Event, Kind, Mesh

EVENT_LEVELS: tuple[str, ...] = ("debug", "info", "warn", "error")
VIDEO_CODECS: tuple[str, ...] = ("av1", "h264")
"""Codecs a VIDEO entity may declare with ``log.log_static(video_entity, codec)``."""

F64 = NDArray[np.float64]

# Column count of each array kind (None: a 1-D kind).
ARRAY_COLUMNS: dict[Kind, int | None] = {
    Kind.VECTOR: None,
    Kind.POINTS3D: 3,
    Kind.KEYPOINTS3D: 3,
    Kind.POINTS2D: 3,
    Kind.BOX2D: None,
    Kind.POLYGON2D: 2,
    Kind.POSE: None,
    Kind.POSES: 7,
    Kind.BOXES3D: 10,
}
FIXED_LENGTH: dict[Kind, int] = {Kind.BOX2D: 4, Kind.POSE: 7}


def row_shape(entity: Entity) -> tuple[int | None, ...]:
    """Shape of one value of an array kind (``None`` = variable length)."""
    cols = ARRAY_COLUMNS[entity.kind]
    if cols is None:
        if entity.kind is Kind.VECTOR:
            return (len(entity.fields) if entity.fields else None,)
        return (FIXED_LENGTH[entity.kind],)
    rows = entity.rows
    if rows is None and entity.kind is Kind.KEYPOINTS3D:
        rows = 21
    return (rows, cols)


def is_fixed_shape(entity: Entity) -> bool:
    """True when every value of this array kind has the same shape (readers stack them)."""
    return entity.kind in ARRAY_COLUMNS and None not in row_shape(entity)


def _fail(entity: Entity, problem: str) -> SchemaError:
    return SchemaError(f"{entity.path} ({entity.kind.value}): {problem}")


def _array(entity: Entity, value: object) -> F64:
    return _ArrayCheck(entity)(value)


class _ArrayCheck:
    """Shape and finiteness check of one array entity (precomputed, it runs per row)."""

    def __init__(self, entity: Entity) -> None:
        self.entity = entity
        self.shape = row_shape(entity)
        self.ndim = len(self.shape)
        self.fixed = self.shape if None not in self.shape else None
        self.single_row = self.ndim == 2 and self.shape[0] == 1

    def __call__(self, value: object) -> F64:
        try:
            arr = np.array(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise _fail(self.entity, f"value is not a float array ({exc})") from None
        shape = arr.shape
        if shape != self.fixed:
            if self.single_row and shape == (self.shape[1],):
                arr = arr.reshape(1, -1)
                shape = arr.shape
            if len(shape) != self.ndim or any(
                want is not None and got != want
                for got, want in zip(shape, self.shape, strict=True)
            ):
                want_s = "(" + ", ".join("N" if s is None else str(s) for s in self.shape) + ")"
                raise _fail(self.entity, f"shape {shape} does not match {want_s}")
        if not math.isfinite(arr.sum()):  # NaN/inf (or a finite overflow): check exactly
            _check_finite(self.entity, arr)
        return arr


def _check_finite(entity: Entity, arr: NDArray[Any]) -> None:
    if np.isinf(arr).any():
        raise _fail(entity, "infinite value refused")
    if not entity.allow_nan and np.isnan(arr).any():
        raise _fail(entity, "NaN refused (this entity does not allow missing values)")


def _calibration(entity: Entity, value: object) -> CameraCalibration:
    if not isinstance(value, CameraCalibration):
        raise _fail(entity, "expected replay.calibration.CameraCalibration, got "
                    f"{type(value).__name__}")  # fmt: skip
    k = np.array(value.k, dtype=np.float64)
    w = np.array(value.world_from_camera, dtype=np.float64)
    p = np.array(value.projection, dtype=np.float64)
    if k.shape != (3, 3) or w.shape != (4, 4) or p.shape != (3, 4):
        raise _fail(entity, f"k {k.shape} must be (3, 3), world_from_camera {w.shape} (4, 4), "
                    f"projection {p.shape} (3, 4)")  # fmt: skip
    if not (np.isfinite(k).all() and np.isfinite(w).all() and np.isfinite(p).all()):
        raise _fail(entity, "non-finite calibration")
    width, height = int(value.width_px), int(value.height_px)
    if width <= 0 or height <= 0:
        raise _fail(entity, f"image size {width}x{height} must be positive")
    return CameraCalibration(k=k, world_from_camera=w, projection=p, width_px=width,
                             height_px=height)  # fmt: skip


def _mesh(entity: Entity, value: object) -> Mesh:
    if not isinstance(value, Mesh):
        raise _fail(entity, f"expected replay.schema.Mesh, got {type(value).__name__}")
    v = np.array(value.vertices_m, dtype=np.float64)
    t = np.array(value.triangles)
    if v.ndim != 2 or v.shape[1] != 3 or t.ndim != 2 or t.shape[1] != 3:
        raise _fail(entity, f"vertices {v.shape} must be (V, 3), triangles {t.shape} (F, 3)")
    if t.size and not np.issubdtype(t.dtype, np.integer):
        raise _fail(entity, f"triangles must be integers, got {t.dtype}")
    t = t.astype(np.int64)
    if t.size and (t.min() < 0 or t.max() >= len(v)):
        raise _fail(entity, f"triangle index out of range [0, {len(v)})")
    if not np.isfinite(v).all():
        raise _fail(entity, "non-finite vertex")
    return Mesh(vertices_m=v, triangles=t)


def _numpy_default(obj: object) -> object:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, tuple | set | frozenset):
        return list(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def _json_clean(entity: Entity, value: object) -> Any:
    """``value`` after a JSON round trip: numpy scalars/arrays become numbers/lists, tuples
    lists, and NaN/±inf become None (JSON has no NaN). SchemaError for anything else."""
    try:
        text = json.dumps(value, default=_numpy_default)
    except (TypeError, ValueError) as exc:
        raise _fail(entity, f"not JSON-serialisable ({exc})") from None
    return json.loads(text, parse_constant=lambda _: None)


def _event(entity: Entity, value: object) -> Event:
    if not isinstance(value, Event):
        raise _fail(entity, f"expected replay.schema.Event, got {type(value).__name__}")
    if not value.name or any(c.isspace() for c in value.name):
        raise _fail(entity, f"event name {value.name!r} must be one word")
    if value.level not in EVENT_LEVELS:
        raise _fail(entity, f"event level {value.level!r} not in {EVENT_LEVELS}")
    detail = _json_clean(entity, value.detail)
    return Event(name=value.name, level=value.level, detail=detail)


def checker(entity: Entity) -> Callable[[object], object]:
    """A function normalising values of ``entity`` (what :func:`normalize` does, precomputed)."""
    if entity.kind in ARRAY_COLUMNS:
        return _ArrayCheck(entity)
    return lambda value: normalize(entity, value)


def normalize(entity: Entity, value: object) -> object:
    """Check ``value`` against ``entity``'s kind and return its canonical form.

    Arrays become float64 of the documented shape; NaN is refused unless
    ``entity.allow_nan``; infinities always. Raises :class:`SchemaError`.
    """
    kind = entity.kind
    if kind in ARRAY_COLUMNS:
        return _array(entity, value)
    if kind is Kind.CALIBRATION:
        return _calibration(entity, value)
    if kind is Kind.MESH:
        return _mesh(entity, value)
    if kind in (Kind.VIDEO, Kind.IMAGE):
        if not isinstance(value, bytes | bytearray | memoryview) or len(value) == 0:
            raise _fail(entity, f"expected non-empty bytes, got {type(value).__name__}")
        data = bytes(value)
        if kind is Kind.IMAGE and image_format(data) is None:
            raise _fail(entity, "image bytes are neither JPEG nor PNG")
        return data
    if kind is Kind.TEXT:
        if not isinstance(value, str):
            raise _fail(entity, f"expected str, got {type(value).__name__}")
        return value
    if kind is Kind.EVENT:
        return _event(entity, value)
    if kind is Kind.RECORD:
        if not isinstance(value, dict) or not all(isinstance(k, str) for k in value):
            raise _fail(entity, f"expected a dict with str keys, got {type(value).__name__}")
        return _json_clean(entity, value)
    raise _fail(entity, "unknown kind")  # pragma: no cover


def image_format(data: bytes) -> str | None:
    """``"jpeg"``/``"png"`` from the magic bytes, else None."""
    if data[:3] == b"\xff\xd8\xff":
        return "jpeg"
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "png"
    return None


def nan_to_none(values: F64) -> list[Any]:
    """A float array as nested lists with NaN as None (for JSON)."""
    out: list[Any] = values.tolist()
    if np.isnan(values).any():
        cleaned: list[Any] = _replace_nan(out)
        return cleaned
    return out


def _replace_nan(obj: Any) -> Any:
    if isinstance(obj, list):
        return [_replace_nan(o) for o in obj]
    if isinstance(obj, float) and math.isnan(obj):
        return None
    return obj


def none_to_nan(obj: Any) -> F64:
    """Inverse of :func:`nan_to_none`."""
    return np.array(_replace_none(obj), dtype=np.float64)


def _replace_none(obj: Any) -> Any:
    if isinstance(obj, list):
        return [_replace_none(o) for o in obj]
    return math.nan if obj is None else obj
