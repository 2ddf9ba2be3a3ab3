"""Numeric tolerances for comparing logs: defaults per unit suffix, per-entity overrides.

A value ``got`` matches ``expected`` when ``|got - expected| <= abs + rel * |expected|``
(NaN matches NaN). The unit of a number comes from the schema: the suffix of a
VECTOR field (``_m``, ``_rad``, ``_n``, ``_kg``, ``_ml``, ``_s``, ``_1``) or the
kind (positions in metres, 2D content in pixels ``px``, quaternions ``_1``).

A tolerance file is TOML (``.toml``) or JSON (``.json``)::

    # tolerances.toml
    [units]                       # override the per-unit defaults
    _m = { abs = 1e-4, rel = 0.0 }
    px = { abs = 0.5 }

    [entities."scores"]           # one entity: every number in it
    abs = 1e-6
    rel = 0.0

    [entities."robot/joints".fields]
    elbow_rad = { abs = 1e-3 }    # one field of a VECTOR entity

    [entities."world/sim/robot/links"]
    ignore = true                 # not compared at all

    [records]
    ignore_keys = ["git_commit", "package_version"]   # keys skipped in RECORD/EVENT values

>>> default_tolerances().for_unit("_m")
Tolerance(abs=1e-05, rel=1e-05)
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from replay.errors import InputError

UNITS: tuple[str, ...] = ("_m", "_rad", "_n", "_kg", "_ml", "_s", "_hz", "_1", "px")


@dataclasses.dataclass(frozen=True)
class Tolerance:
    """Absolute and relative tolerance of one number, in the number's own unit."""

    abs: float = 0.0
    rel: float = 0.0


DEFAULT_UNIT_TOLERANCES: Mapping[str, Tolerance] = {
    "_m": Tolerance(1e-5, 1e-5),  # 10 µm: well above float32 rounding of room-scale positions
    "_rad": Tolerance(1e-5, 1e-5),
    "_n": Tolerance(1e-4, 1e-5),
    "_kg": Tolerance(1e-6, 1e-5),
    "_ml": Tolerance(1e-3, 1e-5),
    "_s": Tolerance(1e-6, 1e-6),
    "_hz": Tolerance(1e-6, 1e-6),
    "_1": Tolerance(1e-6, 1e-5),
    "px": Tolerance(1e-2, 1e-5),
}
"""Defaults per unit suffix: tight enough to catch a real change, loose enough for
float32 storage in ``.rrd`` against float64 in MCAP."""

DEFAULT_IGNORE_KEYS: frozenset[str] = frozenset(
    {"git_commit", "package_version", "run_id", "created_utc", "wall_time_s", "host",
     "derived_from", "source_path", "command", "resimulated_from", "parent"}
)  # fmt: skip
"""RECORD/EVENT keys that legitimately differ between runs of the same code (provenance:
which command wrote the log, what it was re-simulated or branched from)."""


@dataclasses.dataclass(frozen=True)
class EntityTolerance:
    """Override for one entity: a tolerance for all its numbers, per field, or ignore."""

    all: Tolerance | None = None
    fields: Mapping[str, Tolerance] = dataclasses.field(default_factory=dict)
    ignore: bool = False


@dataclasses.dataclass(frozen=True)
class Tolerances:
    """Per-unit defaults, per-entity overrides and record keys to skip."""

    units: Mapping[str, Tolerance]
    entities: Mapping[str, EntityTolerance] = dataclasses.field(default_factory=dict)
    ignore_keys: frozenset[str] = DEFAULT_IGNORE_KEYS

    def for_unit(self, unit: str) -> Tolerance:
        """Tolerance of a number with unit suffix ``unit`` (unknown units: ``_1``)."""
        return self.units.get(unit, self.units["_1"])

    def for_number(self, path: str, unit: str, field: str | None = None) -> Tolerance:
        """Tolerance of one number of entity ``path`` (optionally a VECTOR ``field``)."""
        override = self.entities.get(path)
        if override is not None:
            if field is not None and field in override.fields:
                return override.fields[field]
            if override.all is not None:
                return override.all
        return self.for_unit(unit)

    def ignored(self, path: str) -> bool:
        """True when entity ``path`` is excluded from comparison."""
        override = self.entities.get(path)
        return override is not None and override.ignore


def default_tolerances() -> Tolerances:
    """The per-unit defaults with no overrides."""
    return Tolerances(units=dict(DEFAULT_UNIT_TOLERANCES))


def unit_of_field(name: str) -> str:
    """Unit suffix of a VECTOR field name (``distance_m`` → ``_m``); ``_1`` if none."""
    for unit in UNITS:
        if unit.startswith("_") and name.endswith(unit):
            return unit
    if name.endswith("_px"):
        return "px"
    return "_1"


def _tolerance(where: str, value: Any) -> Tolerance:
    if not isinstance(value, Mapping):
        raise ValueError(f"{where}: expected a table like {{ abs = 1e-6, rel = 0.0 }}")
    unknown = set(value) - {"abs", "rel"}
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {sorted(unknown)} (allowed: abs, rel)")
    numbers: dict[str, float] = {}
    for key in ("abs", "rel"):
        raw = value.get(key, 0.0)
        if isinstance(raw, bool) or not isinstance(raw, int | float) or not raw >= 0:
            raise ValueError(f"{where}.{key}: must be a number >= 0, got {raw!r}")
        numbers[key] = float(raw)
    return Tolerance(numbers["abs"], numbers["rel"])


def parse_tolerances(data: Mapping[str, Any]) -> Tolerances:
    """Build :class:`Tolerances` from a parsed tolerance file; ValueError names the bad key."""
    unknown = set(data) - {"units", "entities", "records"}
    if unknown:
        raise ValueError(f"unknown section(s) {sorted(unknown)} "
                         "(allowed: units, entities, records)")
    units = dict(DEFAULT_UNIT_TOLERANCES)
    for unit, value in dict(data.get("units", {})).items():
        if unit not in UNITS:
            raise ValueError(f"units.{unit}: unknown unit (allowed: {', '.join(UNITS)})")
        units[unit] = _tolerance(f"units.{unit}", value)
    entities: dict[str, EntityTolerance] = {}
    raw_entities = data.get("entities", {})
    if not isinstance(raw_entities, Mapping):
        raise ValueError("entities: expected a table of entity paths")
    for path, value in raw_entities.items():
        where = f"entities.{path!r}"
        if not isinstance(value, Mapping):
            raise ValueError(f"{where}: expected a table")
        bad = set(value) - {"abs", "rel", "fields", "ignore"}
        if bad:
            raise ValueError(f"{where}: unknown key(s) {sorted(bad)} (allowed: abs, rel, "
                             "fields, ignore)")
        ignore = value.get("ignore", False)
        if not isinstance(ignore, bool):
            raise ValueError(f"{where}.ignore: must be true or false")
        overall = None
        if "abs" in value or "rel" in value:
            overall = _tolerance(where, {k: value[k] for k in ("abs", "rel") if k in value})
        fields_raw = value.get("fields", {})
        if not isinstance(fields_raw, Mapping):
            raise ValueError(f"{where}.fields: expected a table of field names")
        fields = {name: _tolerance(f"{where}.fields.{name}", tol)
                  for name, tol in fields_raw.items()}
        entities[path.lstrip("/")] = EntityTolerance(overall, fields, ignore)
    ignore_keys = set(DEFAULT_IGNORE_KEYS)
    records = data.get("records", {})
    if not isinstance(records, Mapping) or set(records) - {"ignore_keys"}:
        raise ValueError("records: only 'ignore_keys = [...]' is allowed")
    keys = records.get("ignore_keys", [])
    if not isinstance(keys, list) or not all(isinstance(k, str) for k in keys):
        raise ValueError("records.ignore_keys: expected a list of strings")
    ignore_keys.update(keys)
    return Tolerances(units, entities, frozenset(ignore_keys))


def load_tolerances(path: str | Path | None) -> Tolerances:
    """Read a ``.toml`` or ``.json`` tolerance file; ``None`` gives the defaults.

    Raises :class:`InputError` (one line naming the file and the problem).
    """
    if path is None:
        return default_tolerances()
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read tolerance file ({exc.__class__.__name__}); "
                         "pass a readable .toml or .json file") from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'TOML'} "
                         f"({str(exc).splitlines()[0]}); fix the syntax") from None
    if not isinstance(data, Mapping):
        raise InputError(f"{path}: expected a table at the top level")
    try:
        return parse_tolerances(data)
    except ValueError as exc:
        raise InputError(f"{path}: {exc}; see replay/tolerances.py for the format") from None
