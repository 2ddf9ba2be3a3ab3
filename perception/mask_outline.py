"""A container mask's outline, row by row: the shape operations of the edge refinements.

All pure functions of a full-resolution boolean mask (H, W), and for
:func:`snap_row_ends` the frame it is on:

- :func:`axis_parts` — the mask's main part and the parts stacked along it (a glass's
  foot below a missed stem);
- :func:`trim_thin_ends` — without its top and bottom rows much narrower than the rest
  (a jug's stream into a cup, a strap on top);
- :func:`snap_row_ends` — each row's two ends moved to the strongest horizontal image
  gradient a few px away: the network's probabilities are upsampled 4–5 ×, and its
  outline sits a few px off the container's;
- :func:`revolve_mask` — completed to the silhouette of a solid of revolution about a
  fitted (possibly tilted) vertical axis (LoDE assumes one too).

:mod:`perception.refine` combines them with the probability masks and GrabCut.

>>> import numpy as np
>>> m = np.zeros((20, 20), bool); m[5:18, 4:16] = True; m[:5, 9] = True  # a stream on top
>>> bool(trim_thin_ends(m)[:5].any()), int(trim_thin_ends(m).sum())
(False, 156)
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray


def axis_parts(mask: NDArray[np.bool_], min_area_frac: float = 0.05) -> NDArray[np.bool_]:
    """The mask's largest 8-connected part and the parts stacked along it: those of at
    least ``min_area_frac`` of its area whose horizontal centre lies within its columns
    (a glass's foot below a missed stem); other blobs are dropped."""
    n, lab, st, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 2:
        return mask.astype(bool)
    areas = st[1:, cv2.CC_STAT_AREA]
    k = 1 + int(np.argmax(areas))
    x0, w = int(st[k, cv2.CC_STAT_LEFT]), int(st[k, cv2.CC_STAT_WIDTH])
    keep = np.zeros(n, bool)
    keep[k] = True
    for j in range(1, n):
        cx = st[j, cv2.CC_STAT_LEFT] + st[j, cv2.CC_STAT_WIDTH] / 2
        keep[j] |= bool(st[j, cv2.CC_STAT_AREA] >= min_area_frac * areas.max()
                        and x0 <= cx <= x0 + w)
    return np.asarray(keep[lab], bool)


def _row_extents(m: NDArray[np.bool_]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Leftmost and rightmost set column of each row (NaN for empty rows)."""
    any_ = m.any(axis=1)
    left = np.where(any_, np.argmax(m, axis=1), np.nan).astype(np.float64)
    right = np.where(any_, m.shape[1] - 1 - np.argmax(m[:, ::-1], axis=1), np.nan)
    return left, right.astype(np.float64)


def trim_thin_ends(mask: NDArray[np.bool_], min_width_frac: float = 0.2) -> NDArray[np.bool_]:
    """The mask without its top and bottom rows narrower than ``min_width_frac`` of the
    median row width (a jug's stream or a strap on top of a cup; a bottle's neck, about
    a third of its body, stays)."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size < 3:
        return mask.astype(bool)
    left, right = _row_extents(mask[rows])
    width = right - left + 1
    ok = np.flatnonzero(width >= min_width_frac * np.median(width))
    out = mask.astype(bool, copy=True)
    out[:rows[ok[0]]] = False
    out[rows[ok[-1]] + 1:] = False
    return out


SNAP_WINDOW_FRAC = 0.04
""":func:`snap_row_ends` looks for a row's edge within this fraction of the mask's median
row width of its end (at least 2 px): the network's probabilities are upsampled 4–5 ×, so
their ends sit a few px off the container's outline."""

SNAP_MIN_GAIN = 1.5
""":func:`snap_row_ends` moves an end only to a gradient this many times the one it is on: an
end already on an edge stays (a rendered clear glass has a second edge just outside its
outline, its refraction of the background; chosen on the renders, benchmarks/README.md
"Two changes at the container's edges")."""

SNAP_SMOOTH_ROWS = 9
""":func:`snap_row_ends` median-filters each side's shift over this many rows (an outline
moves smoothly; one row's stray gradient is not it)."""


def snap_row_ends(frame_bgr: NDArray[np.uint8], mask: NDArray[np.bool_],
                  window_frac: float = SNAP_WINDOW_FRAC,
                  smooth_rows: int = SNAP_SMOOTH_ROWS) -> NDArray[np.bool_]:
    """``mask`` (H, W) with each row's leftmost and rightmost pixel moved to the strongest
    horizontal intensity gradient (grey, Gaussian σ 1 px, Sobel) within ``window_frac`` of
    the median row width of it, when that is at least :data:`SNAP_MIN_GAIN` × the gradient
    at the end (else the end stays: it is on an edge already, or none is in reach); each
    side's shift median-filtered over ``smooth_rows`` rows. Only the two outer ends move
    (a row's inner gaps stay); a row whose ends would cross, or narrower than four
    windows (a stem, a neck), keeps its own, and so does an end on the image's border.
    Pure; an empty mask or one of fewer than 3
    rows comes back as it is."""
    m = np.asarray(mask, bool)
    rows = np.flatnonzero(m.any(axis=1))
    if rows.size < 3:
        return m.copy()
    h, w = m.shape
    sub = m[rows]
    left, right = (e.astype(np.intp) for e in _row_extents(sub))  # rows with pixels: no NaN
    k = max(2, int(window_frac * float(np.median(right - left + 1))))
    offsets = np.arange(-k, k + 1)
    # the gradient only where it is read: the mask's rows and columns, the window and the
    # blur's and Sobel's reach around them
    pad = k + 6
    y0, y1 = max(0, int(rows[0]) - pad), min(h, int(rows[-1]) + 1 + pad)
    x0, x1 = max(0, int(left.min()) - pad), min(w, int(right.max()) + 1 + pad)
    grey = cv2.cvtColor(np.asarray(frame_bgr, np.uint8)[y0:y1, x0:x1],
                        cv2.COLOR_BGR2GRAY).astype(np.float32)
    grad = np.abs(cv2.Sobel(cv2.GaussianBlur(grey, (0, 0), 1.0), cv2.CV_32F, 1, 0, ksize=3))

    def shift(ends: NDArray[np.intp], inward: int) -> NDArray[np.intp]:
        # the step between two pixels peaks on both: of equal peaks, the inner one (the
        # container's own first pixel) is taken, so offsets are tried inside first
        order = offsets[::inward]
        cols = np.clip(ends[:, None] + order[None, :], 0, w - 1)
        g = grad[rows[:, None] - y0, cols - x0]
        best = order[np.argmax(g, axis=1)]
        best[g.max(axis=1) <= SNAP_MIN_GAIN * g[:, k]] = 0  # the end is on an edge already
        if smooth_rows > 1:
            padded = np.pad(best, smooth_rows // 2, mode="edge")
            win = np.lib.stride_tricks.sliding_window_view(padded, smooth_rows | 1)
            best = np.median(win, axis=1).astype(np.intp)
        return np.asarray(np.clip(ends + best, 0, w - 1), np.intp)

    new_left, new_right = shift(left, -1), shift(right, 1)
    # a row whose two ends are within each other's reach (a stem, a neck) is its own: there
    # the window finds the other side's edge, and a px is a large part of its width
    keep = (new_left > new_right) | (right - left + 1 < 4 * k + 1)
    new_left[keep], new_right[keep] = left[keep], right[keep]
    # an end on the image's border is the image's edge, not the container's: it stays
    new_left[left == 0] = 0
    new_right[right == w - 1] = w - 1
    cols = np.arange(w)[None, :]
    out_rows = sub.copy()
    # grow outwards to the new ends, cut inwards up to them
    out_rows |= (cols >= new_left[:, None]) & (cols < left[:, None])
    out_rows |= (cols <= new_right[:, None]) & (cols > right[:, None])
    out_rows &= (cols >= new_left[:, None]) & (cols <= new_right[:, None])
    out = m.copy()
    out[rows] = out_rows
    return out


def revolve_mask(mask: NDArray[np.bool_], unknown: NDArray[np.bool_] | None = None,
                 smooth_frac: float = 0.08, max_tilt: float = 0.3,
                 edge_px: int = 2) -> NDArray[np.bool_]:
    """Complete ``mask`` (H, W) to the silhouette of a solid of revolution.

    On :func:`axis_parts` of the mask, each row's left and right ends are found; an end
    is *reliable* unless ``unknown`` (e.g. the hands' pixels) lies within ``edge_px`` px
    beyond it or it is on the image border. The axis x = a + b·y is fitted to the
    midpoints of the rows with both ends reliable, robustly (least median of squares,
    then least squares on the inliers: up to half the rows may have a side missed;
    tilt abs(b) ≤ ``max_tilt``, more than the held containers reach); each row's
    half-width is the larger of its reliable sides' distances to the
    axis, interpolated across rows with none, and median-filtered over
    ``smooth_frac`` of the rows. The output is every pixel within its row's half-width
    of the axis, from the mask's top row to its bottom row. Pure; the input is returned
    unchanged when it has fewer than 3 rows. Works in the mask's bounding box widened by
    its width on each side (the completion reaches no further)."""
    mask = np.asarray(mask, bool)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size < 3:
        return mask.copy()
    h, w = mask.shape
    span = int(cols[-1] - cols[0] + 1)
    bx0, bx1 = max(0, int(cols[0]) - span), min(w, int(cols[-1]) + 1 + span)
    by0, by1 = int(rows[0]), int(rows[-1]) + 1
    box = (slice(by0, by1), slice(bx0, bx1))
    sub = _revolve_box(mask[box], None if unknown is None else np.asarray(unknown, bool)[box],
                       smooth_frac, max_tilt, edge_px, at_left=bx0 == 0, at_right=bx1 == w)
    out = np.zeros((h, w), bool)
    out[box] = sub
    return out


def _revolve_box(mask: NDArray[np.bool_], unknown: NDArray[np.bool_] | None,
                 smooth_frac: float, max_tilt: float, edge_px: int, at_left: bool,
                 at_right: bool) -> NDArray[np.bool_]:
    """:func:`revolve_mask` inside a box; ``at_left`` / ``at_right``: the box's side is the
    image border (an end there is not reliable)."""
    m = axis_parts(mask)
    rows = np.flatnonzero(m.any(axis=1))
    if rows.size < 3:
        return mask.astype(bool)
    y0, y1 = int(rows[0]), int(rows[-1]) + 1
    h, w = m.shape
    band = m[y0:y1]
    left, right = _row_extents(band)
    unk = (np.zeros((y1 - y0, w), bool) if unknown is None
           else np.asarray(unknown[y0:y1], bool))
    if edge_px > 0:  # unknown pixels just beyond an end make it unreliable
        near = cv2.dilate(unk.astype(np.uint8), np.ones((1, 2 * edge_px + 1), np.uint8)) > 0
    else:
        near = unk
    has = np.isfinite(left)
    li = np.where(has, left, 0).astype(int)
    ri = np.where(has, right, 0).astype(int)
    idx = np.arange(y1 - y0)
    l_ok = has & ((li > 0) | (not at_left)) & ~near[idx, np.maximum(li - 1, 0)]
    r_ok = has & ((ri < w - 1) | (not at_right)) & ~near[idx, np.minimum(ri + 1, w - 1)]
    ys = np.arange(y0, y1, dtype=np.float64)
    mid = (left + right) / 2
    both = l_ok & r_ok
    sel = both if both.sum() >= max(3, 0.2 * len(ys)) else has
    c = np.polyval(_axis_fit(ys[sel], mid[sel], float(np.nanmedian(right - left)),
                             max_tilt), ys)
    half = np.fmax(np.where(l_ok, c - left, np.nan), np.where(r_ok, right - c, np.nan))
    good = np.isfinite(half)
    if good.sum() < 2:
        return mask.astype(bool)
    half = np.interp(idx, np.flatnonzero(good), half[good])
    k = max(1, int(smooth_frac * len(ys))) | 1
    if k > 1:
        pad = np.pad(half, k // 2, mode="edge")
        half = np.median(np.lib.stride_tricks.sliding_window_view(pad, k), axis=1)
    out = np.zeros((h, w), bool)
    out[y0:y1] = np.abs(np.arange(w)[None, :] - c[:, None]) <= half[:, None]
    return out


def _axis_fit(y: NDArray[np.float64], x: NDArray[np.float64], width_px: float,
              max_tilt: float, n_sample: int = 40) -> NDArray[np.float64]:
    """Line x = b·y + a (coefficients (b, a)) through row midpoints, robust to up to half of
    them off (rows with a side missed): least median of squares over the lines through
    pairs of ``n_sample`` evenly spaced rows (abs(b) ≤ ``max_tilt``), then least squares
    on its inliers (within max(2, 0.1 × ``width_px``) px)."""
    flat = np.array([0.0, float(np.median(x))])
    if len(y) < 3 or np.ptp(y) == 0:
        return flat
    pick = np.unique(np.linspace(0, len(y) - 1, min(n_sample, len(y))).round().astype(int))
    i, j = np.triu_indices(len(pick), 1)
    yi, yj, xi, xj = y[pick[i]], y[pick[j]], x[pick[i]], x[pick[j]]
    ok = yj != yi
    b = np.where(ok, (xj - xi) / np.where(ok, yj - yi, 1.0), 0.0)
    cand = np.column_stack([b, xi - b * yi])[ok & (np.abs(b) <= max_tilt)]
    cand = np.vstack([cand, flat])
    resid = np.abs(x[None, :] - (cand[:, :1] * y[None, :] + cand[:, 1:]))
    best = cand[int(np.argmin(np.median(resid, axis=1)))]
    inl = np.abs(x - np.polyval(best, y)) < max(2.0, 0.1 * width_px)
    if inl.sum() >= 3 and np.ptp(y[inl]) > 0:
        fit = np.polyfit(y[inl], x[inl], 1)
        if abs(fit[0]) <= max_tilt:
            return np.asarray(fit, np.float64)
    return np.asarray(best, np.float64)
