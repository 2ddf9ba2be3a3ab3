"""Exact text encodings shared by both sinks and both readers.

The entity descriptor (path, kind, timeline, fields, rows, allow_nan, unit)
travels with the data so a reader never needs this package's schema to know
what it reads; values that the viewer archetypes or Foxglove messages would
store lossily travel as JSON (Python's ``repr`` of a float round-trips
exactly; NaN is written as ``null``).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from replay.calibration import CameraCalibration, from_world_from_camera
from replay.log.validate import nan_to_none, none_to_nan
from replay.schema import Entity, Event, Kind, Mesh, Timeline


def dumps(obj: object) -> str:
    """Deterministic compact JSON (sorted keys, no NaN)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def entity_to_json(entity: Entity) -> str:
    """The descriptor of an entity as JSON."""
    return dumps(
        {
            "path": entity.path,
            "kind": entity.kind.value,
            "timeline": entity.timeline.value,
            "doc": entity.doc,
            "fields": list(entity.fields),
            "rows": entity.rows,
            "allow_nan": entity.allow_nan,
            "unit": entity.unit,
        }
    )


def entity_from_json(text: str) -> Entity:
    """Inverse of :func:`entity_to_json` (raises ValueError/KeyError on bad text)."""
    d = json.loads(text)
    return Entity(
        path=str(d["path"]),
        kind=Kind(d["kind"]),
        timeline=Timeline(d["timeline"]),
        doc=str(d.get("doc", "")),
        fields=tuple(d.get("fields", ())),
        rows=d.get("rows"),
        allow_nan=bool(d.get("allow_nan", False)),
        unit=str(d.get("unit", "")),
    )


def calibration_to_obj(cal: CameraCalibration) -> dict[str, Any]:
    """A calibration as plain lists (exact floats)."""
    return {
        "k": np.asarray(cal.k).tolist(),
        "world_from_camera": np.asarray(cal.world_from_camera).tolist(),
        "width_px": cal.width_px,
        "height_px": cal.height_px,
    }


def calibration_from_obj(d: dict[str, Any]) -> CameraCalibration:
    """Inverse of :func:`calibration_to_obj`."""
    return from_world_from_camera(
        k=np.array(d["k"], dtype=np.float64),
        world_from_camera=np.array(d["world_from_camera"], dtype=np.float64),
        width_px=int(d["width_px"]),
        height_px=int(d["height_px"]),
    )


def mesh_to_obj(mesh: Mesh) -> dict[str, Any]:
    """A mesh as plain lists (exact floats)."""
    return {
        "vertices_m": np.asarray(mesh.vertices_m).tolist(),
        "triangles": np.asarray(mesh.triangles).tolist(),
    }


def mesh_from_obj(d: dict[str, Any]) -> Mesh:
    """Inverse of :func:`mesh_to_obj`."""
    v = np.array(d["vertices_m"], dtype=np.float64).reshape(-1, 3)
    t = np.array(d["triangles"], dtype=np.int64).reshape(-1, 3)
    return Mesh(vertices_m=v, triangles=t)


def event_to_text(event: Event) -> str:
    """``"<name> <detail JSON>"``: how an event reads in a text log."""
    return f"{event.name} {dumps(event.detail)}"


def event_from_text(text: str, level: str) -> Event:
    """Inverse of :func:`event_to_text`."""
    name, _, detail = text.partition(" ")
    return Event(name=name, level=level, detail=json.loads(detail) if detail else {})


def value_to_json(kind: Kind, value: object) -> str:
    """Exact JSON of a MESH, CALIBRATION or RECORD value (or NaN-safe array)."""
    if kind is Kind.MESH:
        assert isinstance(value, Mesh)
        return dumps(mesh_to_obj(value))
    if kind is Kind.CALIBRATION:
        assert isinstance(value, CameraCalibration)
        return dumps(calibration_to_obj(value))
    if isinstance(value, np.ndarray):
        return dumps(nan_to_none(value))
    return dumps(value)


def value_from_json(kind: Kind, text: str) -> object:
    """Inverse of :func:`value_to_json`."""
    obj = json.loads(text)
    if kind is Kind.MESH:
        return mesh_from_obj(obj)
    if kind is Kind.CALIBRATION:
        return calibration_from_obj(obj)
    if kind is Kind.RECORD or kind is Kind.TEXT:
        return obj
    return none_to_nan(obj)
