"""Single-view geometry of a solid of revolution's silhouette: height and width from one mask.

A container is a solid of revolution (LoDE assumes it too). Seen from the side, its
silhouette's height over its widest row is its height over its widest diameter. Seen
from above at an elevation θ (0 = side view, 90° = from straight above), under an
orthographic camera every horizontal circle of radius r at height z projects to an
ellipse of semi-axes r (across) and r·sin θ (up-down) centred z·cos θ above the base's
centre, so the silhouette (the union of those ellipses) is

    H_sil = H·cos θ + (W_top / 2)·sin θ + (W_base / 2)·sin θ

tall — the far half of the top circle shows above the rim, the near half of the base
circle below it — and still max W wide. The top ellipse tells θ: when the rim is the
container's widest circle (cups, glasses, tumblers), the silhouette's top arc is that
circle's far half, ``b = (W_top / 2)·sin θ`` px high from the top row to the rim's
widest row, so ``sin θ = b / (W_top / 2)``. :func:`silhouette_geometry` measures it and
:func:`solid_height_px` inverts the formula. Bottles (a cap on top, the body widest)
give no rim: θ is not measured and the silhouette is taken as a side view.

A held container may be tilted in the image: :func:`upright` turns the mask so the axis
through its rows' midpoints is vertical first.

>>> import numpy as np
>>> m = np.zeros((60, 40), bool); m[10:50, 10:30] = True  # a side view: no top arc
>>> g = silhouette_geometry(m)
>>> round(g.height_px), round(g.width_px), g.sin_elevation
(40, 20, 0.0)
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
from numpy.typing import NDArray

RIM_TOP_FRAC = 0.2
"""The rim is looked for in the silhouette's top this fraction of rows: a row there must
reach :data:`RIM_FULL` of the whole silhouette's widest, or there is no rim to measure (a
bottle's neck, a tumbler's bulge below its rim)."""

RIM_FULL = 0.97
"""The top arc's rows end at the first row from the top at least this fraction of the
widest row (near the top ellipse's centre, its widest chord)."""

MAX_SIN_ELEVATION = 0.9
"""A top arc higher than this × the rim's half-width is no rim (about 64°: a bottle's
shoulders give arcs taller than wide; steeper views leave too little of the height)."""


@dataclasses.dataclass(frozen=True)
class SilhouetteGeometry:
    """What one (upright) container mask says of its solid, in px.

    ``height_px``: the silhouette's rows; ``width_px``: its widest row; ``rim_arc_px``:
    the top arc's height b (0 without a rim); ``base_width_px``: the widest row of the
    bottom 15 % of rows; ``sin_elevation``: b / (width_px / 2) (0 without a rim);
    ``tilt``: the axis's dx/dy that :func:`upright` undid (0 when not asked)."""

    height_px: float
    width_px: float
    rim_arc_px: float
    base_width_px: float
    sin_elevation: float
    tilt: float = 0.0

    @property
    def solid_height_px(self) -> float:
        """The container's height in px at the scale of ``width_px``
        (:func:`solid_height_px`)."""
        return solid_height_px(self.height_px, self.rim_arc_px, self.base_width_px,
                               self.sin_elevation)


def solid_height_px(silhouette_height_px: float, rim_arc_px: float, base_width_px: float,
                    sin_elevation: float) -> float:
    """A solid of revolution's height (px) from its silhouette's: ``(H_sil − b −
    (W_base / 2)·sin θ) / cos θ`` (module docstring); ``rim_arc_px`` = b, the top arc's
    height. With ``sin_elevation`` 0 the silhouette height itself. Pure."""
    s = float(np.clip(sin_elevation, 0.0, MAX_SIN_ELEVATION))
    if s == 0.0:
        return float(silhouette_height_px)
    return float((silhouette_height_px - rim_arc_px - 0.5 * base_width_px * s)
                 / math.sqrt(1.0 - s * s))


def _row_extents(mask: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.float64],
                                                    NDArray[np.float64]]:
    rows = np.flatnonzero(mask.any(axis=1))
    sub = mask[rows]
    left = np.argmax(sub, axis=1).astype(np.float64)
    right = (mask.shape[1] - 1 - np.argmax(sub[:, ::-1], axis=1)).astype(np.float64)
    return rows, left, right


def axis_tilt(mask: NDArray[np.bool_], max_tilt: float = 0.6) -> float:
    """The silhouette's axis as dx/dy: a line through its rows' midpoints (the middle
    80 % of the rows; least squares, then again on the rows within 2 × the median
    residual), clipped to ± ``max_tilt``; 0 for fewer than 5 rows. Pure."""
    rows, left, right = _row_extents(np.asarray(mask, bool))
    if rows.size < 5:
        return 0.0
    lo, hi = int(0.1 * rows.size), int(np.ceil(0.9 * rows.size))
    y, x = rows[lo:hi].astype(np.float64), ((left + right) / 2)[lo:hi]
    if np.ptp(y) == 0:
        return 0.0
    b, a = np.polyfit(y, x, 1)
    r = np.abs(x - (a + b * y))
    keep = r <= max(1.0, 2 * float(np.median(r)))
    if keep.sum() >= 3 and np.ptp(y[keep]) > 0:
        b, a = np.polyfit(y[keep], x[keep], 1)
    return float(np.clip(b, -max_tilt, max_tilt))


def upright(mask: NDArray[np.bool_], tilt: float | None = None
            ) -> tuple[NDArray[np.bool_], float]:
    """The mask turned about its centroid so that its axis (:func:`axis_tilt`, or
    ``tilt`` dx/dy when given) is vertical, on a canvas of its own (twice its bounding
    box's diagonal: positions are not kept, sizes are); and the tilt. Nearest-neighbour:
    no pixel is invented. Pure."""
    m = np.asarray(mask, bool)
    t = axis_tilt(m) if tilt is None else float(tilt)
    if t == 0.0 or not m.any():
        return m.copy(), t
    ys, xs = np.nonzero(m)
    box = m[ys.min():ys.max() + 1, xs.min():xs.max() + 1].astype(np.uint8)
    cy, cx = float(ys.mean() - ys.min()), float(xs.mean() - xs.min())
    side = int(np.ceil(2 * np.hypot(*box.shape))) + 2  # any turn about the centroid fits
    angle = math.degrees(math.atan(t))  # the axis leans right going down by atan(t)
    rot = np.asarray(cv2.getRotationMatrix2D((cx, cy), -angle, 1.0), np.float64)
    rot[:, 2] = rot[:, 2] + np.array([side / 2 - cx, side / 2 - cy])
    out = cv2.warpAffine(box, rot, (side, side), flags=cv2.INTER_NEAREST, borderValue=0)
    return np.asarray(out > 0, bool), t


def rim_arc_px(rows: NDArray[np.float64], widths: NDArray[np.float64]) -> float:
    """The height b (px) of an ellipse's upper half from the widths of its chords: the rows
    ``rows`` (top first) down to the first one at least :data:`RIM_FULL` of the widest,
    each chord ``w = W·sqrt(1 − ((y_c − y) / b)²)`` with W the widest; ``y = y_c − b·u``
    with ``u = sqrt(1 − (w / W)²)`` is fitted by least squares (b ≥ 0). A top with a
    single row gives 0. Pure."""
    w = np.asarray(widths, np.float64)
    y = np.asarray(rows, np.float64)
    full = float(w.max())
    last = int(np.flatnonzero(w >= RIM_FULL * full)[0])
    if last < 1:
        return 0.0
    u = np.sqrt(1.0 - np.minimum(1.0, w[:last + 1] / full) ** 2)
    if np.ptp(u) == 0:
        return float(y[last] - y[0])
    slope, _ = np.polyfit(u, y[:last + 1], 1)  # y = y_c - b·u
    return float(max(0.0, -slope))


def radius_profile_px(upright_mask: NDArray[np.bool_], g: SilhouetteGeometry
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The solid's profile (height z above its base, radius r; px at the scale of
    ``g.width_px``) from an upright silhouette and its geometry ``g``
    (:func:`silhouette_geometry` of that mask). The rows from the rim ellipse's centre
    (``g.rim_arc_px`` below the top) down to the base ellipse's (half the base width
    × sin θ above the bottom) span the solid's height; each row's half-width is the radius
    there. Where the container widens upwards and the camera is above it, the rim's
    ellipse covers the rows just below its centre, so those radii are a little large; the
    perspective the single view ignores (the base farther than the rim) works the other
    way. A rendered C1 1 m away comes within 2 % of its volume from the side and −9 % from
    30–40° above (``tests/perception/test_lode_photo.py``). Base first (z increasing);
    empty for an empty mask. Pure."""
    m = np.asarray(upright_mask, bool)
    if not m.any() or not np.isfinite(g.solid_height_px):
        return np.zeros(0), np.zeros(0)
    rows, left, right = _row_extents(m)
    half = (right - left + 1) / 2.0
    y_rim = float(rows[0]) + g.rim_arc_px
    y_base = float(rows[-1]) - 0.5 * g.base_width_px * g.sin_elevation
    keep = (rows >= y_rim) & (rows <= y_base)
    if keep.sum() < 2 or y_base <= y_rim:
        keep = np.ones(rows.size, bool)
        y_rim, y_base = float(rows[0]), float(rows[-1])
    y, r = rows[keep][::-1].astype(np.float64), half[keep][::-1]
    z = (y_base - y) / (y_base - y_rim) * g.solid_height_px
    return z, r


def silhouette_geometry(mask: NDArray[np.bool_], turn_upright: bool = False
                        ) -> SilhouetteGeometry:
    """Measure a container's silhouette (module docstring): height, widest row, the top
    arc and the elevation it implies (when the rim is the widest circle: a row of the top
    :data:`RIM_TOP_FRAC` of rows is at least :data:`RIM_FULL` of the whole widest; else
    no rim, sin θ = 0), the base's width. ``turn_upright``: undo the axis's
    tilt first (:func:`upright`). An arc above :data:`MAX_SIN_ELEVATION` × the half-width
    is no rim either. NaNs for an empty mask. Pure."""
    m = np.asarray(mask, bool)
    tilt = 0.0
    if turn_upright:
        m, tilt = upright(m)
    if not m.any():
        nan = float("nan")
        return SilhouetteGeometry(nan, nan, nan, nan, nan, tilt)
    rows, left, right = _row_extents(m)
    width = right - left + 1
    height = float(rows[-1] - rows[0] + 1)
    widest = float(width.max())
    n_top = max(1, int(np.ceil(RIM_TOP_FRAC * len(rows))))
    n_base = max(1, int(np.ceil(0.15 * len(rows))))
    base = float(width[-n_base:].max())
    top = width[:n_top]
    arc, s = 0.0, 0.0
    if top.max() >= RIM_FULL * widest:
        arc = rim_arc_px(rows[:n_top].astype(np.float64), top)
        s = arc / (0.5 * float(top.max()))
        if s > MAX_SIN_ELEVATION:  # no ellipse that flat: a neck or shoulders, not a rim
            arc, s = 0.0, 0.0
    return SilhouetteGeometry(height, widest, arc, base, s, tilt)
