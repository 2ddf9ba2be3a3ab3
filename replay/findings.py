"""Findings of the automatic failure analysis, and small helpers the detectors share.

A :class:`Finding` says what went wrong (``kind``), over which frames, how
bad (``severity``) and on what evidence (a JSON-ready dict of measured
numbers). Detectors are pure functions ``Episode -> list[Finding]``.

>>> Finding("not_executed", 0, 10, "error", "no grasp executed").frames
'0-10'
>>> runs(np.array([0, 1, 1, 0, 1], dtype=bool))
[(1, 2), (4, 4)]
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay import schema
from replay.log import Channel, Episode

SEVERITIES: tuple[str, ...] = ("info", "warn", "error")

KINDS: tuple[str, ...] = (
    "target_switching",
    "wrong_object",
    "hand_missing",
    "hand_implausible",
    "hand_jump",
    "hands_swapped",
    "no_safe_region",
    "not_executed",
    "arm_cannot_follow",
    "robot_collision",
    "slip",
    "drop",
    "tip_over",
    "missed_delivery",
    "perception_sim_mismatch",
)
"""Every finding kind :mod:`replay.diagnose` can report."""


@dataclasses.dataclass(frozen=True)
class Finding:
    """One diagnosed failure: kind, inclusive frame range, severity, summary and evidence."""

    kind: str
    frame_start: int
    frame_end: int
    severity: str
    summary: str
    evidence: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown finding kind {self.kind!r}")
        if self.severity not in SEVERITIES:
            raise ValueError(f"unknown severity {self.severity!r}")

    @property
    def frames(self) -> str:
        """The frame range as text, ``"12-40"``."""
        return f"{self.frame_start}-{self.frame_end}"

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict (evidence numbers rounded to 6 significant digits)."""
        return {"kind": self.kind, "frame_start": self.frame_start, "frame_end": self.frame_end,
                "severity": self.severity, "summary": self.summary,
                "evidence": jsonable(self.evidence)}


def jsonable(value: Any) -> Any:
    """Numbers, arrays and containers made JSON-serialisable (NaN → None)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return None if f != f else float(f"{f:.6g}")
    return value


def runs(mask: NDArray[np.bool_], min_length: int = 1) -> list[tuple[int, int]]:
    """Inclusive ``(start, end)`` index pairs of the True runs of ``mask``."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    padded = np.concatenate([[False], m, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    pairs = [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]
    return [(a, b) for a, b in pairs if b - a + 1 >= min_length]


def merge_close(pairs: list[tuple[int, int]], gap: int) -> list[tuple[int, int]]:
    """Merge ranges separated by at most ``gap`` indices."""
    merged: list[tuple[int, int]] = []
    for a, b in sorted(pairs):
        if merged and a - merged[-1][1] <= gap:
            merged[-1] = (merged[-1][0], max(b, merged[-1][1]))
        else:
            merged.append((a, b))
    return merged


def channel(ep: Episode, template: schema.Entity, **names: str) -> Channel | None:
    """The channel of a (template) entity, or None when the log does not have it."""
    path = schema.entity(template, **names).path if names else template.path
    return ep.channels.get(path)


def column(ch: Channel, *fields: str) -> NDArray[np.float64]:
    """The values of ``fields`` of a vector channel by name (``schema`` field names), float64
    ``(T,)`` for one field, ``(T, len(fields))`` for several; KeyError for an unknown one."""
    names = ch.entity.fields
    missing = [f for f in fields if f not in names]
    if missing:
        raise KeyError(f"{ch.path}: no field {missing[0]!r} (fields: {', '.join(names)})")
    values = np.asarray(ch.values, dtype=np.float64).reshape(len(ch), len(names))
    idx = [names.index(f) for f in fields]
    return values[:, idx[0]] if len(idx) == 1 else values[:, idx]


def events(ep: Episode, name: str | None = None) -> list[tuple[int, int, schema.Event]]:
    """``(frame, t_ns, event)`` of the EVENTS entity, optionally only those named ``name``."""
    ch = ep.channels.get(schema.EVENTS.path)
    if ch is None:
        return []
    out = []
    for f, t, ev in zip(ch.frames, ch.times_ns, ch.values, strict=True):
        if name is None or ev.name == name:
            out.append((int(f), int(t), ev))
    return out


def outcome(ep: Episode) -> str | None:
    """The last logged OUTCOME, or None."""
    ch = ep.channels.get(schema.OUTCOME.path)
    if ch is None or len(ch.values) == 0:
        return None
    return str(ch.values[-1])


def last_frame(ep: Episode) -> int:
    """The largest frame index of any channel (0 for an empty episode)."""
    frames = [int(np.max(ch.frames)) for ch in ep.channels.values() if len(ch.frames)]
    return max(frames, default=0)


def phase_at(ep: Episode) -> list[tuple[int, int, str]]:
    """Phase changes as ``(frame, t_ns, phase)``."""
    ch = ep.channels.get(schema.PHASE.path)
    if ch is None:
        return []
    return [(int(f), int(t), str(v)) for f, t, v in zip(ch.frames, ch.times_ns, ch.values,
                                                       strict=True)]


def grasp_frame(ep: Episode) -> int | None:
    """Frame of the grasp: the first ``grasp`` event, else the first GRASP_FORCES row."""
    found = events(ep, "grasp")
    if found:
        return found[0][0]
    ch = ep.channels.get(schema.GRASP_FORCES.path)
    if ch is not None and len(ch.frames):
        return int(ch.frames[0])
    return None


def hand_points(ep: Episode, side: str, prefer: tuple[schema.Entity, ...] = (
        schema.HAND_KEYPOINTS, schema.HAND_KEYPOINTS_RAW, schema.SIM_HAND_KEYPOINTS),
) -> tuple[NDArray[np.int64], NDArray[np.float64], str] | None:
    """``(frames, keypoints (T, 21, 3), path)`` of one hand from the first entity present."""
    for template in prefer:
        ch = channel(ep, template, side=side)
        if ch is not None and len(ch.frames):
            return np.asarray(ch.frames), np.asarray(ch.values, dtype=np.float64), ch.entity.path
    return None
