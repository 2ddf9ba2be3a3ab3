"""Container dimensions in mm from one side-view photo with a coin for scale.

The CORSMAL product photos (``../shared/corsmal/real/products/``) show one container
from the side on a white background, a £1 coin standing beside it
(:mod:`perception.coin`). Where the coin stands in about the container's plane, its
mm per px converts the container mask's extent into mm: height (its rows), width at the
top (the widest row of the top :data:`TOP_FRAC` of rows: the rim, or a wine glass's
bowl just under it) and at the bottom (the widest of the bottom :data:`BOTTOM_FRAC`: the
base or a stemmed glass's foot), compared with the official CCM annotation's "height",
"width at the top", "width at the bottom" (:func:`container_sizes_mm`).

Perspective: a coin *nearer* the camera than the container's axis by d, at a distance Z,
looks (Z / (Z − d)) larger, so every mm figure comes out (1 − d / Z) too small; a coin
farther back, too large. A side view also shows a sliver of the rim's ellipse above the
rim when the camera is above it, which adds to the height.

>>> import numpy as np
>>> m = np.zeros((100, 80), bool); m[10:90, 20:60] = True
>>> s = product_scores(m, 0.5, (40.0, 20.0, 20.0))
>>> s["height_mm"], s["top_width_mm"], s["err_h_pct"], s["within"]
(40.0, 20.0, 0.0, True)
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.evaluate_real import WITHIN_PCT
from replay.errors import InputError

TOP_FRAC = 0.2
"""The top fraction of a silhouette's rows whose widest row is the width at the top (as
:data:`perception.single_view.RIM_TOP_FRAC`)."""

BOTTOM_FRAC = 0.15
"""The bottom fraction of rows whose widest row is the width at the bottom (as the base
of :func:`perception.single_view.silhouette_geometry`)."""


def silhouette_extent_px(mask: NDArray[np.bool_]) -> tuple[float, float, float]:
    """(height, width at the top, width at the bottom) of a mask in px (module
    docstring); NaNs when empty. Pure."""
    m = np.asarray(mask, bool)
    rows = np.flatnonzero(m.any(axis=1))
    if rows.size == 0:
        return math.nan, math.nan, math.nan
    sub = m[rows]
    left = np.argmax(sub, axis=1)
    right = m.shape[1] - 1 - np.argmax(sub[:, ::-1], axis=1)
    width = (right - left + 1).astype(np.float64)
    n_top = max(1, int(math.ceil(TOP_FRAC * rows.size)))
    n_bot = max(1, int(math.ceil(BOTTOM_FRAC * rows.size)))
    return (float(rows[-1] - rows[0] + 1), float(width[:n_top].max()),
            float(width[-n_bot:].max()))


def _pct(est: float, true: float) -> float:
    return 100.0 * (est - true) / true if true > 0 else math.nan


def product_scores(mask: NDArray[np.bool_], mm_per_px: float,
                   known_mm: tuple[float, float, float] | None) -> dict[str, Any]:
    """One photo's container mask measured: px extents, mm by the coin's ``mm_per_px``
    (``height_mm``, ``top_width_mm``, ``bottom_width_mm``), and with ``known_mm``
    (height, width at the top, width at the bottom) the errors in per cent
    (``err_h_pct``, ``err_w_pct``, ``err_wb_pct``), ``within`` (height and top width
    within :data:`WITHIN_PCT`), and the ratio-only figures that need no coin
    (``ratio_h_mm`` = known top width × height px ÷ top width px, ``ratio_w_mm`` the
    reverse, their errors ``ratio_err_h_pct`` / ``ratio_err_w_pct``). Pure."""
    return extent_scores(silhouette_extent_px(mask), mm_per_px, known_mm)


def extent_scores(extent_px: tuple[float, float, float], mm_per_px: float,
                  known_mm: tuple[float, float, float] | None) -> dict[str, Any]:
    """:func:`product_scores` of an extent (height, top width, bottom width; px) given
    directly, e.g. read off the photo by eye. Pure."""
    hp, wtp, wbp = (float(v) for v in extent_px)
    out: dict[str, Any] = {"height_px": hp, "top_width_px": wtp, "bottom_width_px": wbp,
                           "mm_per_px": mm_per_px, "height_mm": hp * mm_per_px,
                           "top_width_mm": wtp * mm_per_px,
                           "bottom_width_mm": wbp * mm_per_px}
    if known_mm is None:
        return out
    h, wt, wb = known_mm
    out.update({"true_h_mm": h, "true_w_mm": wt, "true_wb_mm": wb,
                "err_h_pct": _pct(out["height_mm"], h),
                "err_w_pct": _pct(out["top_width_mm"], wt),
                "err_wb_pct": _pct(out["bottom_width_mm"], wb)})
    out["within"] = bool(abs(out["err_h_pct"]) <= WITHIN_PCT
                         and abs(out["err_w_pct"]) <= WITHIN_PCT)
    ok = np.isfinite(hp) and wtp > 0
    out["ratio_h_mm"] = wt * hp / wtp if ok else math.nan
    out["ratio_w_mm"] = h * wtp / hp if ok else math.nan
    out["ratio_err_h_pct"] = _pct(out["ratio_h_mm"], h)
    out["ratio_err_w_pct"] = _pct(out["ratio_w_mm"], wt)
    out["ratio_within"] = bool(abs(out["ratio_err_h_pct"]) <= WITHIN_PCT
                               and abs(out["ratio_err_w_pct"]) <= WITHIN_PCT)
    return out


def container_sizes_mm(annotation_csv: Path) -> dict[str, tuple[float, float, float]]:
    """Per container id (``C1`` …, ``CCM7`` …, :func:`replay.ccm.ccm_container_id`) of an
    official CCM annotation file: (height, width at the top, width at the bottom) in mm.
    :class:`InputError` when unreadable or when one container's rows disagree."""
    from replay.ccm import read_official_annotations

    out: dict[str, tuple[float, float, float]] = {}
    for r in read_official_annotations(Path(annotation_csv)).values():
        size = tuple(round(1000.0 * r[k], 3) for k in ("height_m", "width_top_m",
                                                         "width_bottom_m"))
        prev = out.setdefault(r["container_id"], size)  # type: ignore[arg-type]
        if prev != size:
            raise InputError(f"{annotation_csv}: container {r['container_id']} has two "
                             f"sizes ({prev} and {size} mm)")
    return out
