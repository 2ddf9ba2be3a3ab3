"""Full-resolution container masks and their refinement at the container's edges.

The segmenter works at about 320 px wide (1/4 of a CCM frame), so its masks are
blocky at full resolution. Three ways to get the full-resolution mask of a
tracked container, all pure functions of the frame and the network's
probabilities:

- :func:`fine_mask` — the container probability upsampled bilinearly and
  thresholded inside the dilated tracked mask (what perception did so far);
- :func:`guided_mask` — the same probability upsampled with an edge-aware
  *guided filter* (He et al.) whose guide is the grey frame, so the mask
  boundary snaps to image edges nearby;
- :func:`grabcut_mask` — OpenCV's GrabCut (colour models of object and
  background, graph cut) in a window around the track, initialised from the
  probabilities: sure object where the network is confident, sure background
  far from the track, "probable" in between. A gate keeps the network's mask
  when GrabCut's area moves by more than a factor (colour models fail when the
  object has the background's colour: transparent glasses).

>>> import numpy as np
>>> probs = np.zeros((3, 8, 8), np.float32); probs[0] = 1
>>> probs[1, 2:6, 3:5], probs[0, 2:6, 3:5] = 0.9, 0.1
>>> m = fine_mask(probs, probs[1] > 0.5, 4, (32, 32))
>>> m.shape, bool(m[12, 14]), bool(m[0, 0])
((32, 32), True, False)
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

REFINEMENTS = ("none", "guided", "grabcut")
"""Names accepted by :func:`refine` (``none`` = :func:`fine_mask`)."""


def _upsampled(prob: NDArray[np.float32], scale: int, shape: tuple[int, int]
               ) -> NDArray[np.float32]:
    h, w = shape
    big = cv2.resize(prob, (prob.shape[1] * scale, prob.shape[0] * scale),
                     interpolation=cv2.INTER_LINEAR)
    out = np.zeros(shape, np.float32)
    hh, ww = min(h, big.shape[0]), min(w, big.shape[1])
    out[:hh, :ww] = big[:hh, :ww]
    return out


def _region(track_lowres: NDArray[np.bool_], scale: int, shape: tuple[int, int],
            grow: int = 1) -> NDArray[np.bool_]:
    """The tracked low-res mask dilated by ``grow`` low-res px, at full resolution."""
    k = np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)
    reg = cv2.dilate(track_lowres.astype(np.uint8), k)
    big = np.repeat(np.repeat(reg, scale, axis=0), scale, axis=1)
    out = np.zeros(shape, bool)
    hh, ww = min(shape[0], big.shape[0]), min(shape[1], big.shape[1])
    out[:hh, :ww] = big[:hh, :ww] > 0
    return out


def fine_mask(probs: NDArray[np.float32], track_lowres: NDArray[np.bool_], scale: int,
              shape: tuple[int, int], threshold: float = 0.4) -> NDArray[np.bool_]:
    """Full-resolution (H, W) mask: container probability (``probs`` (3, h, w)) upsampled
    bilinearly, above ``threshold``, inside the tracked mask dilated by one low-res px."""
    big = _upsampled(np.asarray(probs[1], np.float32), scale, shape)
    return (big > threshold) & _region(track_lowres, scale, shape)


def guided_filter(guide: NDArray[np.floating[Any]], src: NDArray[np.floating[Any]],
                  radius_px: int, eps: float) -> NDArray[np.float32]:
    """Edge-preserving guided filter of ``src`` by the grey ``guide`` (both (H, W) float,
    guide in [0, 1]); ``radius_px`` the box radius, ``eps`` the regulariser (guide
    variance below it is smoothed over)."""
    k = (2 * radius_px + 1, 2 * radius_px + 1)

    def box(a: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
        return np.asarray(cv2.blur(a, k, borderType=cv2.BORDER_REFLECT), np.float32)

    mi, mp = box(guide), box(src)
    cov = box(guide * src) - mi * mp
    var = box(guide * guide) - mi * mi
    a = cov / (var + eps)
    b = mp - a * mi
    return np.asarray(box(a) * guide + box(b), np.float32)


def _window(region: NDArray[np.bool_], pad_frac: float, min_pad: int
            ) -> tuple[int, int, int, int] | None:
    rows, cols = np.flatnonzero(region.any(axis=1)), np.flatnonzero(region.any(axis=0))
    if rows.size == 0:
        return None
    h, w = region.shape
    y0, y1, x0, x1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    py = max(min_pad, int((y1 - y0) * pad_frac))
    px = max(min_pad, int((x1 - x0) * pad_frac))
    return max(0, x0 - px), max(0, y0 - py), min(w, x1 + px), min(h, y1 + py)


def guided_mask(frame_bgr: NDArray[np.uint8], probs: NDArray[np.float32],
                track_lowres: NDArray[np.bool_], scale: int, threshold: float = 0.4,
                eps: float = 2e-3) -> NDArray[np.bool_]:
    """:func:`fine_mask` with the upsampling done by a guided filter (radius = 2 × scale)
    in a window around the track: the boundary follows the frame's edges."""
    shape = (int(frame_bgr.shape[0]), int(frame_bgr.shape[1]))
    region = _region(track_lowres, scale, shape, grow=2)
    win = _window(region, 0.1, 2 * scale)
    out = np.zeros(shape, bool)
    if win is None:
        return out
    x0, y0, x1, y1 = win
    big = _upsampled(np.asarray(probs[1], np.float32), scale, shape)[y0:y1, x0:x1]
    grey = cv2.cvtColor(frame_bgr[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY).astype(np.float32) / 255
    filt = guided_filter(grey, big, max(2, 2 * scale), eps)
    out[y0:y1, x0:x1] = (filt > threshold) & region[y0:y1, x0:x1]
    return out


def grabcut_mask(frame_bgr: NDArray[np.uint8], probs: NDArray[np.float32],
                 track_lowres: NDArray[np.bool_], scale: int, threshold: float = 0.4,
                 iterations: int = 3, max_side_px: int = 200, sure_fg: float = 0.85,
                 area_gate: float = 1.6, seed: int = 0) -> NDArray[np.bool_]:
    """GrabCut in a window around the track initialised from the container probability
    (sure object > ``sure_fg`` inside the track, probable object > ``threshold``,
    probable background in the dilated track, sure background elsewhere in the window);
    the window is worked at most ``max_side_px`` on its longer side. Falls back to
    :func:`fine_mask` when GrabCut's area differs from it by more than ``area_gate``×.
    Deterministic (OpenCV's RNG is seeded with ``seed``)."""
    shape = (int(frame_bgr.shape[0]), int(frame_bgr.shape[1]))
    base = fine_mask(probs, track_lowres, scale, shape, threshold)
    region = _region(track_lowres, scale, shape, grow=2)
    win = _window(region, 0.15, 3 * scale)
    if win is None or not base.any():
        return base
    x0, y0, x1, y1 = win
    f = min(1.0, max_side_px / max(x1 - x0, y1 - y0))
    size = (max(2, int(round((x1 - x0) * f))), max(2, int(round((y1 - y0) * f))))
    img = cv2.resize(frame_bgr[y0:y1, x0:x1], size, interpolation=cv2.INTER_AREA)
    p = cv2.resize(_upsampled(np.asarray(probs[1], np.float32), scale, shape)[y0:y1, x0:x1],
                   size, interpolation=cv2.INTER_LINEAR)
    track = cv2.resize(_region(track_lowres, scale, shape, grow=0)[y0:y1, x0:x1]
                       .astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
    reg = cv2.resize(region[y0:y1, x0:x1].astype(np.uint8), size,
                     interpolation=cv2.INTER_NEAREST) > 0
    gc = np.full(p.shape, cv2.GC_BGD, np.uint8)
    gc[reg] = cv2.GC_PR_BGD
    gc[reg & (p > threshold)] = cv2.GC_PR_FGD
    core = cv2.erode(((p > sure_fg) & track).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    gc[core] = cv2.GC_FGD
    if not (gc == cv2.GC_FGD).any() and not (gc == cv2.GC_PR_FGD).any():
        return base
    if (gc == cv2.GC_BGD).sum() < 20:  # window is all track: no background model
        gc[0, :] = gc[-1, :] = gc[:, 0] = gc[:, -1] = cv2.GC_BGD
    cv2.setRNGSeed(seed)
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    try:
        # cv2's stub wants a rect; with GC_INIT_WITH_MASK it is unused and None is allowed
        cv2.grabCut(img, gc, None, bgd, fgd, iterations,  # type: ignore[call-overload]
                    cv2.GC_INIT_WITH_MASK)
    except cv2.error:
        return base
    fg = (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)
    full = cv2.resize(fg.astype(np.uint8), (x1 - x0, y1 - y0),
                      interpolation=cv2.INTER_NEAREST) > 0
    out = np.zeros(shape, bool)
    out[y0:y1, x0:x1] = full
    ratio = (out.sum() + 1) / (base.sum() + 1)
    if ratio > area_gate or ratio < 1 / area_gate:
        return base
    return out


def refine(method: str, frame_bgr: NDArray[np.uint8], probs: NDArray[np.float32],
           track_lowres: NDArray[np.bool_], scale: int, threshold: float = 0.4
           ) -> NDArray[np.bool_]:
    """The full-resolution container mask by ``method`` (one of :data:`REFINEMENTS`)."""
    if method == "none":
        return fine_mask(probs, track_lowres, scale,
                         (int(frame_bgr.shape[0]), int(frame_bgr.shape[1])), threshold)
    if method == "guided":
        return guided_mask(frame_bgr, probs, track_lowres, scale, threshold)
    if method == "grabcut":
        return grabcut_mask(frame_bgr, probs, track_lowres, scale, threshold)
    raise ValueError(f"unknown refinement {method!r}; expected one of {REFINEMENTS}")
