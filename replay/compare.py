"""Compare two episodes entity by entity: presence, timelines, shapes, then values.

Pure functions over :class:`replay.log.Episode` (so an ``.mcap`` golden can be
compared with an ``.rrd`` candidate). Every difference is a :class:`Divergence`;
:func:`compare_episodes` keeps the first one per entity and orders them by time,
so ``result.first`` is where the two runs start to differ.

>>> from replay.tolerances import default_tolerances
>>> r = Comparison(divergences=(), n_entities=0, n_rows=0)
>>> r.matched
True
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay import schema
from replay.log import Channel, Episode
from replay.tolerances import Tolerances, default_tolerances, unit_of_field

CHECKS: tuple[str, ...] = ("presence", "timeline", "shape", "value")


@dataclasses.dataclass(frozen=True)
class Divergence:
    """One difference: which entity, which check, where (frame, row, element), what."""

    entity: str
    check: str  # one of CHECKS
    message: str
    frame: int | None = None
    t_ns: int | None = None
    index: str = ""  # element within the row, e.g. "[0, 2]" or "delivery_1"
    expected: str = ""
    got: str = ""

    def line(self) -> str:
        """One human-readable line."""
        where = f" frame {self.frame}" if self.frame is not None else ""
        idx = f" {self.index}" if self.index else ""
        values = f": expected {self.expected}, got {self.got}" if self.expected or self.got else ""
        return f"{self.entity}{where}{idx} [{self.check}] {self.message}{values}"

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Comparison:
    """All divergences found (first per entity, in time order) and what was compared."""

    divergences: tuple[Divergence, ...]
    n_entities: int
    n_rows: int
    ignored: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()  # what the reader should know first (other recordings, ...)

    @property
    def matched(self) -> bool:
        """True when nothing diverged."""
        return not self.divergences

    @property
    def first(self) -> Divergence | None:
        """The earliest divergence by sim time (static and whole-entity problems first)."""
        return self.divergences[0] if self.divergences else None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        by_check = {c: sum(d.check == c for d in self.divergences) for c in CHECKS}
        return {
            "matched": self.matched,
            "n_entities": self.n_entities,
            "n_rows": self.n_rows,
            "n_diverging_entities": len(self.divergences),
            "by_check": by_check,
            "ignored": list(self.ignored),
            "notes": list(self.notes),
            "first": self.first.as_dict() if self.first else None,
            "divergences": [d.as_dict() for d in self.divergences],
        }


# --------------------------------------------------------------------------
def _fmt(value: Any) -> str:
    if isinstance(value, float | np.floating):
        return f"{float(value):.9g}"
    if isinstance(value, np.ndarray):
        return np.array2string(value, precision=6, threshold=12)
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


def _element_units(entity: schema.Entity, shape: tuple[int, ...]) -> NDArray[np.str_]:
    """Unit suffix of every element of one row of ``entity``."""
    kind = entity.kind
    if kind is schema.Kind.VECTOR and entity.fields and shape == (len(entity.fields),):
        return np.array([unit_of_field(f) for f in entity.fields])
    units = np.full(shape, "_m" if kind in (schema.Kind.POINTS3D, schema.Kind.KEYPOINTS3D,
                                            schema.Kind.MESH) else "_1", dtype=object)
    if kind in (schema.Kind.POINTS2D, schema.Kind.BOX2D, schema.Kind.POLYGON2D):
        units[...] = "px"
        if kind is schema.Kind.POINTS2D and shape and shape[-1] == 3:
            units[..., 2] = "_1"
    if kind in (schema.Kind.POSE, schema.Kind.POSES) and shape and shape[-1] == 7:
        units[..., :3] = "_m"
        units[..., 3:] = "_1"
    if kind is schema.Kind.BOXES3D and shape and shape[-1] == 10:  # centre, half sizes: m
        units[..., :6] = "_m"
    return units.astype(str)


def _tolerance_arrays(
    entity: schema.Entity, shape: tuple[int, ...], tol: Tolerances
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    units = _element_units(entity, shape)
    fields: Sequence[str | None] = (
        list(entity.fields) if entity.kind is schema.Kind.VECTOR and entity.fields
        and shape == (len(entity.fields),) else [None] * int(np.prod(shape, dtype=np.int64))
    )  # fmt: skip
    abs_, rel = np.empty(units.size), np.empty(units.size)
    for i, (unit, field) in enumerate(zip(units.ravel(), fields, strict=True)):
        t = tol.for_number(entity.path, str(unit), field)
        abs_[i], rel[i] = t.abs, t.rel
    return abs_.reshape(shape), rel.reshape(shape)


def _close(
    expected: NDArray[Any], got: NDArray[Any], abs_: NDArray[np.float64], rel: NDArray[np.float64]
) -> NDArray[np.bool_]:
    e = np.asarray(expected, dtype=np.float64)
    g = np.asarray(got, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.abs(g - e) <= abs_ + rel * np.abs(e)
    result: NDArray[np.bool_] = ok | (np.isnan(e) & np.isnan(g)) | ((e == g) & np.isinf(e))
    return result


def _quaternion_fix(
    entity: schema.Entity, expected: NDArray[Any], got: NDArray[Any]
) -> NDArray[Any]:
    """q and -q are the same rotation: flip ``got`` quaternions to the golden's hemisphere."""
    if entity.kind not in (schema.Kind.POSE, schema.Kind.POSES) or got.shape[-1] != 7:
        return got
    got = np.array(got, dtype=np.float64, copy=True)
    dot = np.nansum(np.asarray(expected, np.float64)[..., 3:] * got[..., 3:], axis=-1)
    got[..., 3:][dot < 0] *= -1.0
    return got


def _index_label(entity: schema.Entity, idx: tuple[int, ...]) -> str:
    if entity.kind is schema.Kind.VECTOR and entity.fields and len(idx) == 1:
        return entity.fields[idx[0]]
    return str(list(idx))


_TolCache = dict[tuple[int, ...], tuple[NDArray[np.float64], NDArray[np.float64]]]


def _compare_arrays(
    entity: schema.Entity, ch_e: Channel, expected: NDArray[Any], got: NDArray[Any],
    tol: Tolerances, row_offset: int = 0, cache: _TolCache | None = None,
) -> Divergence | None:
    """First element out of tolerance in stacked rows ``(T, *shape)``."""
    got = _quaternion_fix(entity, expected, got)
    shape = tuple(expected.shape[1:])
    cache = {} if cache is None else cache
    if shape not in cache:
        cache[shape] = _tolerance_arrays(entity, shape, tol)
    abs_, rel = cache[shape]
    ok = _close(expected, got, abs_, rel)
    if bool(ok.all()):
        return None
    bad = np.argwhere(~ok)[0]
    row = int(bad[0]) + row_offset
    idx = tuple(int(i) for i in bad[1:])
    return Divergence(
        entity.path, "value", "value out of tolerance", frame=_frame(ch_e, row),
        t_ns=_t(ch_e, row), index=_index_label(entity, idx),
        expected=_fmt(expected[tuple(bad)]), got=_fmt(got[tuple(bad)]),
    )


def _frame(ch: Channel, row: int) -> int | None:
    return int(ch.frames[row]) if row < len(ch.frames) else None


def _t(ch: Channel, row: int) -> int | None:
    return int(ch.times_ns[row]) if row < len(ch.times_ns) else None


def _compare_objects(
    path: str, expected: Any, got: Any, tol: Tolerances, where: str = ""
) -> tuple[str, str, str] | None:
    """Recursive comparison of JSON-like values; numbers by their key's unit suffix."""
    if isinstance(expected, Mapping) and isinstance(got, Mapping):
        keys_e = {k for k in expected if k not in tol.ignore_keys}
        keys_g = {k for k in got if k not in tol.ignore_keys}
        if keys_e != keys_g:
            return (f"{where}.keys" if where else "keys",
                    f"{sorted(keys_e - keys_g)} only in the golden",
                    f"{sorted(keys_g - keys_e)} only in the candidate")
        for k in sorted(keys_e):
            sub = _compare_objects(path, expected[k], got[k], tol, f"{where}.{k}" if where else k)
            if sub:
                return sub
        return None
    if isinstance(expected, list | tuple) and isinstance(got, list | tuple):
        if len(expected) != len(got):
            return (where or "length", f"length {len(expected)}", f"length {len(got)}")
        for i, (a, b) in enumerate(zip(expected, got, strict=True)):
            sub = _compare_objects(path, a, b, tol, f"{where}[{i}]")
            if sub:
                return sub
        return None
    num = (int, float, np.integer, np.floating)
    if isinstance(expected, num) and isinstance(got, num) and not isinstance(expected, bool):
        key = where.rsplit(".", 1)[-1].split("[")[0]
        t = tol.for_number(path, unit_of_field(key), key)
        e, g = float(expected), float(got)
        if (math.isnan(e) and math.isnan(g)) or abs(g - e) <= t.abs + t.rel * abs(e):
            return None
        return (where, _fmt(e), _fmt(g))
    if isinstance(expected, np.ndarray) or isinstance(got, np.ndarray):
        return _compare_objects(path, np.asarray(expected).tolist(), np.asarray(got).tolist(),
                                tol, where)
    if expected != got:
        return (where, _fmt(expected), _fmt(got))
    return None


def _as_plain(value: Any) -> Any:
    """Events, meshes and calibrations as JSON-like values for :func:`_compare_objects`."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _as_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def _values_of(ch: Channel) -> tuple[NDArray[Any] | None, list[Any]]:
    values = ch.values
    if isinstance(values, np.ndarray) and values.dtype.kind in "fiub":
        return values, []
    return None, list(values)


def compare_channel(golden: Channel, candidate: Channel, tol: Tolerances) -> Divergence | None:
    """First divergence between two channels of the same entity (timeline, shape, value)."""
    entity = golden.entity
    path = entity.path
    n_e, n_g = len(golden.times_ns), len(candidate.times_ns)
    n = min(n_e, n_g)
    fe, fg = np.asarray(golden.frames), np.asarray(candidate.frames)
    te, tg = np.asarray(golden.times_ns), np.asarray(candidate.times_ns)
    differ = np.flatnonzero((fe[:n] != fg[:n]) | (te[:n] != tg[:n]))
    if differ.size:
        r = int(differ[0])
        return Divergence(path, "timeline", f"row {r} is at a different time",
                          frame=int(fe[r]), t_ns=int(te[r]),
                          expected=f"frame {int(fe[r])} / {int(te[r])} ns",
                          got=f"frame {int(fg[r])} / {int(tg[r])} ns")
    if n_e != n_g:
        r = n
        longer = golden if n_e > n_g else candidate
        return Divergence(path, "timeline", "different number of rows",
                          frame=_frame(longer, r), t_ns=_t(longer, r),
                          expected=f"{n_e} rows", got=f"{n_g} rows")
    arr_e, list_e = _values_of(golden)
    arr_g, list_g = _values_of(candidate)
    if arr_e is not None and arr_g is not None:
        if arr_e.shape != arr_g.shape:
            return Divergence(path, "shape", "rows have a different shape",
                              frame=_frame(golden, 0), t_ns=_t(golden, 0),
                              expected=str(arr_e.shape[1:]), got=str(arr_g.shape[1:]))
        return _compare_arrays(entity, golden, arr_e, arr_g, tol)
    rows_e = list(arr_e) if arr_e is not None else list_e
    rows_g = list(arr_g) if arr_g is not None else list_g
    cache: _TolCache = {}
    for r, (a, b) in enumerate(zip(rows_e, rows_g, strict=True)):
        if isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype.kind in "fiu":
            if a.shape != b.shape:
                return Divergence(path, "shape", f"row {r} has a different shape",
                                  frame=_frame(golden, r), t_ns=_t(golden, r),
                                  expected=str(a.shape), got=str(b.shape))
            d = _compare_arrays(entity, golden, a[None], b[None], tol, row_offset=r, cache=cache)
            if d:
                return d
            continue
        diff = _compare_objects(path, _as_plain(a), _as_plain(b), tol)
        if diff:
            where, exp, got = diff
            return Divergence(path, "value", "value differs", frame=_frame(golden, r),
                              t_ns=_t(golden, r), index=where, expected=exp, got=got)
    return None


def compare_episodes(
    golden: Episode, candidate: Episode, tolerances: Tolerances | None = None
) -> Comparison:
    """Compare every entity of two episodes; see the module docstring for the order."""
    tol = tolerances or default_tolerances()
    paths_e = {p for p in golden.channels if not tol.ignored(p)}
    paths_g = {p for p in candidate.channels if not tol.ignored(p)}
    ignored = tuple(sorted((set(golden.channels) | set(candidate.channels)) - paths_e - paths_g))
    found: list[Divergence] = []
    for p in sorted(paths_e - paths_g):
        found.append(_absent(golden.channels[p], "entity missing from the candidate"))
    for p in sorted(paths_g - paths_e):
        found.append(_absent(candidate.channels[p], "entity not in the golden log"))
    rows = 0
    for p in sorted(paths_e & paths_g):
        rows += len(golden.channels[p].times_ns)
        d = compare_channel(golden.channels[p], candidate.channels[p], tol)
        if d:
            found.append(d)
    order = {c: i for i, c in enumerate(CHECKS)}
    found.sort(key=lambda d: (d.t_ns if d.t_ns is not None else -1, order[d.check], d.entity))
    return Comparison(tuple(found), len(paths_e | paths_g), rows, ignored,
                      comparison_notes(golden, candidate))  # fmt: skip


def comparison_notes(golden: Episode, candidate: Episode) -> tuple[str, ...]:
    """What a reader of a comparison should know before its divergences: the logs are of
    different recordings (``recording_id`` in ``meta/run``), or one was read truncated."""
    notes = []
    ids = [str(e.metadata.get("recording_id", "")) for e in (golden, candidate)]
    if all(ids) and ids[0] != ids[1]:
        notes.append(f"the logs are of different recordings: golden {ids[0]}, "
                     f"candidate {ids[1]}")  # fmt: skip
    for name, e in (("golden", golden), ("candidate", candidate)):
        if e.truncated:
            notes.append(f"the {name} log is truncated (read with --allow-truncated): "
                         "what it lacks at the end is compared as missing")  # fmt: skip
    return tuple(notes)


def _absent(present: Channel, message: str) -> Divergence:
    """A presence divergence, placed at the first row of the side that has the entity (so a
    branch that never grasps diverges where the parent's grasp rows begin); static or empty
    entities have no time and come first."""
    timed = present.entity.timeline is not schema.Timeline.STATIC and len(present) > 0
    return Divergence(present.path, "presence", message,
                      frame=_frame(present, 0) if timed else None,
                      t_ns=_t(present, 0) if timed else None)  # fmt: skip


def format_comparison(result: Comparison, golden: str, candidate: str, limit: int = 20) -> str:
    """Terminal text: verdict, first divergence, then one line per diverging entity."""
    notes = [f"note: {n}" for n in result.notes]
    if result.matched:
        return "\n".join([f"MATCH: {candidate} matches {golden} "
                          f"({result.n_entities} entities, {result.n_rows} rows)", *notes])
    first = result.first
    assert first is not None
    lines = [
        f"MISMATCH: {candidate} differs from {golden} in {len(result.divergences)} of "
        f"{result.n_entities} entities",
        *notes,
        f"first divergence: {first.line()}",
    ]
    for d in result.divergences[:limit]:
        lines.append(f"  {d.line()}")
    if len(result.divergences) > limit:
        lines.append(f"  ... and {len(result.divergences) - limit} more (use --json)")
    return "\n".join(lines)
