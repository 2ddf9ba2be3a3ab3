"""Replace the estimated properties with another pipeline's or with ground truth.

The trajectories (centroid, orientation, hands, boxes) stay ours, so two
pipelines can be compared on the same motion; what is replaced is the
container's capacity/volume, masses, filling and dimensions (DESIGN §6).

Challenge CSV formats
---------------------
* 2021–22: ``Configuration ID, Container capacity, Container mass, Filling
  mass, None, Pasta, Rice, Water, Filling type, Empty, Half-full, Full,
  Filling level, Width at the top, Width at the bottom, Height, Object
  safety, Distance, Angle difference, Execution time`` — capacity mL, masses
  g, lengths mm; filling type 0 none / 1 pasta / 2 rice / 3 water, level 0
  empty / 1 half / 2 full; the None…Water and Empty…Full columns are
  probabilities.
* 2020: ``Container ID, Sequence, Filling type, Filling level, Container
  Capacity``.

The oracle (``source="oracle"``) takes the true properties from
:func:`replay.oracle.oracle_estimates` when the recording's ground truth is
at hand, else from the catalog + annotation + CCM name.

``−1`` (or an empty cell) means *not estimated*: our value is kept (NaN if we
had none). Any other cell of a column read must be a finite number in range
(capacity, container mass, widths, height > 0; filling mass >= 0; probabilities
in [0, 1]), else the CSV is refused in one line naming the line and column.
With ``--recording``, it must be the recording the estimates are of.
A row is matched to our recording by the configuration id (2021–22)
or by (container number, sequence) (2020), from the recording's annotation row
(``sequence``, a number); ``row_id`` (``--row``) picks one explicitly. A row whose id
is not the recording's is never applied unless picked so, even in a one-row CSV; two
rows with the same id are refused. Only when the recording's id is unknown (no numeric
``sequence``) is a one-row CSV taken as its — by ``run``/``batch --estimator csv:FILE``
(one recording's CSV); ``import-estimates`` then asks for ``--row``.

When dimensions change, our LoDE profile is rescaled to them (heights by the
height ratio, radii by a scale linear in height from bottom to top); without a
profile a frustum of the given widths and height is used.

>>> parse_csv_text("Container ID,Sequence,Filling type,Filling level,Container Capacity\\n"
...                "1,0,3,2,520\\n")[0]["capacity_ml"]
520.0
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from replay.containers import (
    CONTAINERS,
    DENSITY_G_PER_ML,
    FILLING_LEVELS,
    FILLING_TYPES,
    filling_class,
    parse_ccm_name,
    volume_from_profile_ml,
)
from replay.errors import InputError
from replay.estimates import Estimates
from replay.schema import FILLING_CLASSES

FMT_2021 = "2021-22"
FMT_2020 = "2020"


def _norm(name: str) -> str:
    return " ".join(name.strip().lower().replace("_", " ").split())


def _num(text: Any) -> float:
    """A CSV cell as a number; NaN for −1 / empty / non-numbers."""
    try:
        v = float(str(text).strip())
    except ValueError:
        return math.nan
    return math.nan if v == -1 else v


# The columns read as quantities: column (normalised name) -> (unit, lower bound, the bound
# allowed?, upper bound). -1 or an empty cell = not estimated; any other value must be a
# finite number in range, else the row would give a silently wrong score.
_RANGES: dict[str, tuple[str, float, bool, float]] = {
    "container capacity": ("mL", 0.0, False, math.inf),
    "container mass": ("g", 0.0, False, math.inf),
    "filling mass": ("g", 0.0, True, math.inf),
    "width at the top": ("mm", 0.0, False, math.inf),
    "width at the bottom": ("mm", 0.0, False, math.inf),
    "height": ("mm", 0.0, False, math.inf),
    **{name: ("", 0.0, True, 1.0)
       for name in ("none", "pasta", "rice", "water", "empty", "half-full", "full")},
    "filling type": ("", 0.0, True, 3.0),
    "filling level": ("", 0.0, True, 2.0),
}  # fmt: skip
_RANGES_2020 = ("container capacity", "filling type", "filling level")


def _check_cell(where: str, column: str, text: Any, unit: str, lo: float, lo_ok: bool,
                hi: float) -> None:  # fmt: skip
    """InputError (one line naming ``where``, the file and row, and the column) unless the
    cell is empty, -1 or a finite number in (lo, hi] — [lo, hi] with ``lo_ok`` — in
    ``unit`` (mL, g, mm; none for probabilities and class codes)."""
    cell = str(text if text is not None else "").strip()
    if cell == "":
        return
    try:
        v = float(cell)
    except ValueError:
        v = math.nan
    if v == -1:
        return
    if math.isfinite(v) and (lo <= v if lo_ok else lo < v) and v <= hi:
        return
    bound = (f"between {lo:g} and {hi:g}" if math.isfinite(hi)
             else f"{'>=' if lo_ok else '>'} {lo:g}")  # fmt: skip
    raise InputError(f"{where}, column '{column}': {cell!r} is not a valid value "
                     f"(must be a finite number {bound}{' ' + unit if unit else ''}, or -1 = "
                     "not estimated); fix the cell")


def parse_csv_text(text: str, where: str = "csv") -> list[dict[str, Any]]:
    """Rows of a challenge CSV (either format) in our units (mL, kg, m; NaN = not estimated)."""
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is None:
        raise InputError(f"{where}: empty CSV")
    cols = {_norm(c): c for c in reader.fieldnames}
    if "configuration id" in cols:
        fmt = FMT_2021
    elif "container id" in cols and "sequence" in cols:
        fmt = FMT_2020
    else:
        raise InputError(
            f"{where}: not a CORSMAL challenge CSV (need 'Configuration ID' or "
            f"'Container ID, Sequence'; got {', '.join(reader.fieldnames[:6])})"
        )

    def get(row: dict[str, str], name: str) -> float:
        key = cols.get(name)
        return _num(row.get(key, "")) if key else math.nan

    def check(row: dict[str, str], line: int) -> None:
        ids = ("configuration id",) if fmt == FMT_2021 else ("container id", "sequence")
        label = ", ".join(f"{cols[k]} {str(row.get(cols[k]) or '').strip()}" for k in ids)
        for name in _RANGES if fmt == FMT_2021 else _RANGES_2020:
            if name in cols:
                _check_cell(f"{where} line {line} ({label})", cols[name], row.get(cols[name]),
                            *_RANGES[name])

    rows = []
    for i, row in enumerate(reader):
        out: dict[str, Any] = {"format": fmt, "line": i + 2}
        check(row, i + 2)
        if fmt == FMT_2021:
            out["id"] = get(row, "configuration id")
            out["capacity_ml"] = get(row, "container capacity")
            out["container_mass_kg"] = get(row, "container mass") / 1000
            out["filling_mass_kg"] = get(row, "filling mass") / 1000
            out["filling_type"] = get(row, "filling type")
            out["filling_level"] = get(row, "filling level")
            out["width_top_m"] = get(row, "width at the top") / 1000
            out["width_bottom_m"] = get(row, "width at the bottom") / 1000
            out["height_m"] = get(row, "height") / 1000
            types = [get(row, c) for c in ("none", "pasta", "rice", "water")]
            levels = [get(row, c) for c in ("empty", "half-full", "full")]
            out["type_probs"] = types if all(math.isfinite(v) for v in types) else None
            out["level_probs"] = levels if all(math.isfinite(v) for v in levels) else None
        else:
            out["id"] = (get(row, "container id"), get(row, "sequence"))
            out["filling_type"] = get(row, "filling type")
            out["filling_level"] = get(row, "filling level")
            out["capacity_ml"] = get(row, "container capacity")
            for k in ("container_mass_kg", "filling_mass_kg", "width_top_m", "width_bottom_m",
                      "height_m"):  # fmt: skip
                out[k] = math.nan
            out["type_probs"] = out["level_probs"] = None
        for k in ("filling_type", "filling_level"):
            v = out[k]
            if math.isfinite(v) and (
                v != int(v) or not 0 <= v <= (3 if k == "filling_type" else 2)
            ):
                raise InputError(f"{where} line {out['line']}: {k} {v} out of range")
        rows.append(out)
    return rows


def _class_probs(row: dict[str, Any]) -> np.ndarray | None:
    """(8,) class probabilities from type × level probabilities or the decided labels."""
    t, lv = row["filling_type"], row["filling_level"]
    if row.get("type_probs") and row.get("level_probs"):
        tp, lp = np.asarray(row["type_probs"], float), np.asarray(row["level_probs"], float)
        p = np.zeros(len(FILLING_CLASSES))
        p[0] = tp[0] + lp[0]  # none or empty
        for ti, name in enumerate(("pasta", "rice", "water"), start=1):
            p[FILLING_CLASSES.index(f"{name}50")] = tp[ti] * lp[1]
            p[FILLING_CLASSES.index(f"{name}90")] = tp[ti] * lp[2]
        if p.sum() > 0:
            probs: np.ndarray = p / p.sum()
            return probs
    if math.isfinite(t) and math.isfinite(lv):
        label = filling_class(FILLING_TYPES[int(t)], FILLING_LEVELS[int(lv)])
        if int(t) == 0 or int(lv) == 0:
            label = "empty"
        p = np.zeros(len(FILLING_CLASSES))
        p[FILLING_CLASSES.index(label)] = 1.0
        return p
    return None


def rescale_profile(
    profile_m: np.ndarray, width_top_m: float, width_bottom_m: float, height_m: float
) -> np.ndarray:
    """Our profile (H, 2) rescaled to the given widths and height (NaN inputs keep ours).

    Radii are scaled by a factor linear in height from the bottom's to the top's, each the
    given radius over our widest radius in that end's :data:`END_BAND` of the height (a
    visual hull's rim and base taper over the last millimetres: scaling by the end samples
    alone would blow the body up); the end rows then take the given radii exactly."""
    prof = np.asarray(profile_m, dtype=np.float64)
    if len(prof) < 2:
        if not all(math.isfinite(v) for v in (width_top_m, width_bottom_m, height_m)):
            return prof
        z = np.linspace(-height_m / 2, height_m / 2, 40)
        return np.stack([z, np.linspace(width_bottom_m / 2, width_top_m / 2, 40)], axis=1)
    z, r = prof[:, 0].copy(), prof[:, 1].copy()
    h0 = z[-1] - z[0]
    if math.isfinite(height_m) and h0 > 0:
        z = (z - z[0]) * height_m / h0
        z -= z[-1] / 2
    u = (z - z[0]) / max(z[-1] - z[0], 1e-9)
    r_bot, r_top = float(np.max(r[u <= END_BAND])), float(np.max(r[u >= 1 - END_BAND]))
    bot_ok = math.isfinite(width_bottom_m) and r_bot > 0
    top_ok = math.isfinite(width_top_m) and r_top > 0
    s_bot = width_bottom_m / (2 * r_bot) if bot_ok else 1.0
    s_top = width_top_m / (2 * r_top) if top_ok else 1.0
    out = np.stack([z, r * (s_bot + (s_top - s_bot) * u)], axis=1)
    if bot_ok:
        out[0, 1] = width_bottom_m / 2
    if top_ok:
        out[-1, 1] = width_top_m / 2
    return out


END_BAND = 0.15
"""Fraction of the height at each end whose widest radius is matched to the given width."""


def apply_properties(est: Estimates, row: dict[str, Any], source: str) -> Estimates:
    """Our estimates with the row's properties (NaN fields keep ours)."""

    def pick(new: float, ours: float) -> float:
        return float(new) if math.isfinite(new) else float(ours)

    top = pick(row.get("width_top_m", math.nan), est.width_top_m)
    bot = pick(row.get("width_bottom_m", math.nan), est.width_bottom_m)
    height = pick(row.get("height_m", math.nan), est.height_m)
    profile = rescale_profile(est.width_profile_m, top, bot, height)
    if len(profile) >= 2 and len(est.width_profile_m) >= 2:
        ratio = profile[:, 1] / np.maximum(est.width_profile_m[:, 1], 1e-9)
        scale_r = np.interp(est.shape_points_m[:, 2], est.width_profile_m[:, 0], ratio)
        h0 = est.width_profile_m[-1, 0] - est.width_profile_m[0, 0]
        scale_z = (profile[-1, 0] - profile[0, 0]) / h0 if h0 > 0 else 1.0
        pts = est.shape_points_m * np.column_stack(
            [scale_r, scale_r, np.full(len(scale_r), scale_z)]
        )
    elif len(profile) >= 2:
        ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        pts = np.stack([(profile[:, 1:2] * np.cos(ang)).ravel(),
                        (profile[:, 1:2] * np.sin(ang)).ravel(),
                        np.repeat(profile[:, 0], len(ang))], axis=1)  # fmt: skip
    else:
        pts = est.shape_points_m
    volume = pick(row.get("capacity_ml", math.nan), est.volume_ml)
    dims_changed = any(
        math.isfinite(row.get(k, math.nan)) for k in ("width_top_m", "width_bottom_m", "height_m")
    )
    if not math.isfinite(row.get("capacity_ml", math.nan)) and dims_changed and len(profile) >= 2:
        volume = volume_from_profile_ml(profile[:, 0], profile[:, 1])
    probs = _class_probs(row)
    filling_probs = est.filling_probs if probs is None else np.tile(probs, (est.n_frames, 1))
    label = est.filling_class if probs is None else FILLING_CLASSES[int(np.argmax(probs))]
    m_c = pick(row.get("container_mass_kg", math.nan), est.container_mass_kg)
    m_f = row.get("filling_mass_kg", math.nan)
    if not math.isfinite(m_f):
        from replay.containers import parse_filling_class

        ftype, level = parse_filling_class(label)
        m_f = (
            level
            * (volume if math.isfinite(volume) else 0.0)
            * DENSITY_G_PER_ML.get(ftype, 0)
            / 1000
        )
    total = (m_c if math.isfinite(m_c) else 0.0) + m_f
    return dataclasses.replace(
        est, source=source, width_top_m=top, width_bottom_m=bot,
        width_max_m=(float(2 * np.max(profile[:, 1])) if len(profile) >= 2 and dims_changed
                     else est.width_max_m),
        height_m=height, width_profile_m=profile, shape_points_m=pts, volume_ml=volume,
        filling_probs=filling_probs, filling_class=label, container_mass_kg=m_c,
        filling_mass_kg=float(m_f), mass_kg=float(total),
        extra={**est.extra, "imported_from": source, "imported_row": row.get("line")},
    )  # fmt: skip


RUN_ADVICE = ("give a CSV with this recording's row (run and batch have no --row; "
              "'handover import-estimates CSV --row ID' picks a row explicitly)")
"""What to do when no row can be matched, for ``run``/``batch --estimator csv:FILE``."""

BATCH_ADVICE = ("a batch of several recordings matches rows by configuration id only (a "
                "one-row CSV is not taken as every recording's): run each recording alone "
                "with 'handover run REC --estimator csv:FILE', or give a CSV of recordings "
                "whose annotation has their ids (real CCM folders)")
"""What to do when no row can be matched in ``batch --estimator csv:FILE``."""

ROW_ADVICE = "pass --row ID to pick a row explicitly"
"""What to do when no row can be matched, for ``import-estimates``."""


def parse_row_id(row_id: str, fmt: str, where: str) -> float | tuple[float, ...]:
    """``--row``: a configuration id (2021–22) or ``container,sequence`` (2020) as numbers;
    InputError (one line) otherwise."""
    parts = [p.strip() for p in row_id.split(",")]
    need = 2 if fmt == FMT_2020 else 1
    example = "'1,3' (container, sequence)" if fmt == FMT_2020 else "'7' (the configuration id)"
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != need or not all(math.isfinite(v) for v in values):
        raise InputError(f"--row {row_id!r}: not a row id of {where} ({fmt} format); give "
                         f"e.g. {example}")  # fmt: skip
    return values if need == 2 else values[0]


def _show(rid: Any) -> str:
    if isinstance(rid, tuple):
        return ",".join(f"{v:g}" for v in rid)
    return f"{rid:g}" if isinstance(rid, float) else str(rid)


def _check_unique(rows: list[dict[str, Any]], where: str) -> None:
    """InputError when two rows have the same id: which is meant cannot be told."""
    seen: dict[Any, int] = {}
    for r in rows:
        rid = r["id"]
        ids = rid if isinstance(rid, tuple) else (rid,)
        if not all(math.isfinite(v) for v in ids):
            continue
        if rid in seen:
            raise InputError(f"{where}: lines {seen[rid]} and {r['line']} both have id "
                             f"{_show(rid)}; keep one row per id")  # fmt: skip
        seen[rid] = r["line"]


def _ids(rows: list[dict[str, Any]], at_most: int = 8) -> str:
    """The rows' ids for a message: the first ``at_most``, then "..."."""
    shown = ", ".join(_show(r["id"]) for r in rows[:at_most])
    return shown + (", ..." if len(rows) > at_most else "")


def _match(rows: list[dict[str, Any]], recording_id: str, annotation: dict[str, Any] | None,
           row_id: str | None, where: str, single_row: bool = True,
           advice: str = RUN_ADVICE) -> dict[str, Any]:  # fmt: skip
    _check_unique(rows, where)
    fmt = rows[0]["format"]
    if row_id is not None:
        want: Any = parse_row_id(row_id, fmt, where)
        for r in rows:
            if r["id"] == want:
                return r
        raise InputError(f"{where}: --row {row_id}: no row with that id (ids: "
                         f"{_ids(rows)}); give one of them")  # fmt: skip
    seq = (annotation or {}).get("sequence")
    if not isinstance(seq, int | float) or isinstance(seq, bool):
        # the recording's id is unknown: a one-row CSV is taken as its (run/batch), unless
        # the caller can pick the row explicitly (import-estimates --row)
        if len(rows) == 1 and single_row:
            return rows[0]
        what = "one row" if len(rows) == 1 else f"{len(rows)} rows"
        raise InputError(f"{where}: {what} and no configuration id known for "
                         f"{recording_id} (its annotation has no numeric 'sequence'), so "
                         f"which row is its cannot be told; {advice}")  # fmt: skip
    cid = recording_id.split("/")[0]
    number = float(cid[1:]) if cid[:1] == "C" and cid[1:].isdigit() else math.nan
    want = (number, float(seq)) if fmt == FMT_2020 else float(seq)
    for r in rows:
        if r["id"] == want:
            return r
    raise InputError(f"{where}: no row with id {_show(want)} for {recording_id} (ids: "
                     f"{_ids(rows)}); {advice}")  # fmt: skip


def csv_row(path: Path, recording_id: str, annotation: dict[str, Any] | None = None,
            row_id: str | None = None, single_row: bool = True,
            advice: str = RUN_ADVICE) -> dict[str, Any]:  # fmt: skip
    """The challenge CSV's row of ``recording_id`` (see the module's notes on matching):
    ``row_id`` when given, else by the configuration id its ``annotation`` gives.
    ``single_row``: take a one-row CSV as the recording's when its id is unknown;
    ``advice``: what the error of an unmatched row tells to do. :class:`InputError` (one
    line) for a missing or empty file or no matching row."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: CSV not found")
    rows = parse_csv_text(path.read_text(encoding="utf-8-sig"), str(path))
    if not rows:
        raise InputError(f"{path}: no rows")
    return _match(rows, recording_id, annotation, row_id, str(path), single_row, advice)


def import_csv(path: Path, est: Estimates, annotation: dict[str, Any] | None = None,
               row_id: str | None = None, team: str | None = None, single_row: bool = True,
               advice: str = RUN_ADVICE) -> Estimates:  # fmt: skip
    """Our estimates with the properties from a challenge CSV row (:func:`csv_row`)."""
    row = csv_row(path, est.recording_id, annotation, row_id, single_row, advice)
    return apply_properties(est, row, f"csv:{team or Path(path).stem}")


def oracle_row(container_id: str | None, recording_id: str,
               annotation: dict[str, Any] | None) -> dict[str, Any]:  # fmt: skip
    """The true properties as a row (catalog + annotation + CCM name)."""
    spec = CONTAINERS.get(container_id or "")
    ann = annotation or {}
    if spec is None and not ann:
        raise InputError(f"{recording_id}: no ground truth known (container id, annotation)")

    def val(key: str, default: float) -> float:
        v = ann.get(key)
        return float(v) if isinstance(v, int | float) else default

    try:
        name = parse_ccm_name(recording_id.split("/")[-1])
        ftype, level = name.filling_type, name.filling_level
    except ValueError:
        ftype, level = str(ann.get("filling_type", "none")), val("filling_level", 0.0)
    nan = math.nan
    cap = val("capacity_ml", spec.capacity_ml if spec else nan)
    return {
        "line": None,
        "capacity_ml": cap,
        "container_mass_kg": val("container_mass_kg", spec.mass_kg if spec else nan),
        "filling_mass_kg": val("filling_mass_kg",
                               level * cap * DENSITY_G_PER_ML.get(ftype, 0.0) / 1000),
        "filling_type": float(FILLING_TYPES.index(ftype)) if ftype in FILLING_TYPES else nan,
        "filling_level": float(FILLING_LEVELS.index(level)) if level in FILLING_LEVELS else nan,
        "width_top_m": val("width_top_m", spec.width_top_m if spec else nan),
        "width_bottom_m": val("width_bottom_m", spec.width_bottom_m if spec else nan),
        "height_m": val("height_m", spec.height_m if spec else nan),
        "type_probs": None,
        "level_probs": None,
    }  # fmt: skip


_PROPERTIES = (
    "shape_points_m", "width_profile_m", "width_top_m", "width_bottom_m", "width_max_m",
    "height_m", "volume_ml", "filling_probs", "filling_class", "container_mass_kg",
    "filling_mass_kg", "mass_kg",
)  # fmt: skip
"""The fields an importer replaces; trajectories (centroid, orientation, hands, boxes) stay."""


def import_oracle(est: Estimates, container_id: str | None,
                  annotation: dict[str, Any] | None,
                  true_profile_m: np.ndarray | None = None,
                  ground_truth: Any = None) -> Estimates:  # fmt: skip
    """Our trajectories with the true properties.

    With the recording's ground truth, the properties come from
    :func:`replay.oracle.oracle_estimates` (true surface points, profile,
    dimensions, filling, masses); otherwise from the catalog, the annotation
    row and the CCM name (plus ``true_profile_m`` when given).
    """
    if ground_truth is not None:
        from replay.oracle import oracle_estimates

        truth = oracle_estimates(est.recording_id, ground_truth, annotation or {})
        n = est.n_frames
        fields: dict[str, Any] = {k: getattr(truth, k) for k in _PROPERTIES}
        probs = np.asarray(truth.filling_probs)
        fields["filling_probs"] = np.tile(probs[-1] if len(probs) else
                                          np.full(len(FILLING_CLASSES), 1 / len(FILLING_CLASSES)),
                                          (n, 1))  # fmt: skip
        return dataclasses.replace(
            est, source="oracle", **fields,
            extra={**est.extra, "imported_from": "oracle", "oracle_module": "replay.oracle"},
        )  # fmt: skip
    row = oracle_row(container_id, est.recording_id, annotation)
    out = apply_properties(est, row, "oracle")
    if true_profile_m is not None and len(true_profile_m) >= 2:
        prof = np.asarray(true_profile_m, float)
        ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        pts = np.stack([(prof[:, 1:2] * np.cos(ang)).ravel(), (prof[:, 1:2] * np.sin(ang)).ravel(),
                        np.repeat(prof[:, 0], len(ang))], axis=1)  # fmt: skip
        out = dataclasses.replace(out, width_profile_m=prof, shape_points_m=pts)
    return out


def import_estimates(source: str, estimates: Path, recording: str | None,
                     team: str | None = None, row_id: str | None = None) -> Estimates:  # fmt: skip
    """CLI entry: ``source`` is a CSV path or ``oracle``; ``estimates`` our ``.npz``."""
    est = Estimates.load(estimates)
    annotation, container, profile, gt = None, None, None, None
    if recording is not None:
        from perception.recording import open_recording

        rec = open_recording(recording)
        if est.recording_id and rec.recording_id != est.recording_id:
            # its annotation/ground truth would label our trajectories with another
            # recording's properties: a silently wrong score later
            raise InputError(f"--recording {recording}: is {rec.recording_id}, but {estimates} "
                             f"holds estimates of {est.recording_id}; give the recording the "
                             "estimates were made from (or its estimates.npz)")  # fmt: skip
        annotation, container = rec.annotation, rec.container_id
        gt = rec.ground_truth(masks=False)
        profile = None if gt is None else gt.width_profile_m
    else:
        container = est.recording_id.split("/")[0]
    if source == "oracle":
        return import_oracle(est, container, annotation, profile, gt)
    return import_csv(Path(source), est, annotation, row_id, team, single_row=False,
                      advice=ROW_ADVICE)
