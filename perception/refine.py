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
  object has the background's colour: transparent glasses). Given the hands' 2D
  keypoints, their bones are seeded "probable background": the grip cue raises the
  network's container odds on the fingers, and the colour models then tell skin
  from the container's colour where they differ; and the pixels on the hands whose
  colour is the hand's own, not the container's (:func:`skin_pixels`), are seeded
  *sure* background (an opaque container is never seen through a finger);
- ``revolve`` — the container is a solid of revolution (LoDE assumes it too): the
  GrabCut mask completed row by row to a silhouette symmetric about a fitted axis
  (:func:`perception.mask_outline.revolve_mask`), each row's half-width taken from the
  side that is not against a hand (hidden, not absent). It fills what the network
  misses on clear glass (a body that shows only the background, a faint side) and the
  part of a cup behind the fingers.

``grabcut`` and ``revolve`` end with each row's two ends snapped to the image's edges
(:func:`perception.mask_outline.snap_row_ends`); the row-by-row shape operations live in
:mod:`perception.mask_outline`, the probability masks, GrabCut, the hands' skin and the
choice of method (:func:`refine`) here.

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

from perception.mask_outline import revolve_mask, snap_row_ends, trim_thin_ends

REFINEMENTS = ("none", "guided", "grabcut", "revolve", "auto")
"""Names accepted by :func:`refine` (``none`` = :func:`fine_mask`)."""

AUTO_OPAQUE = 0.3
"""``auto``: ``grabcut`` when the filling classifier's probability of *unknown* (an opaque
container: its content cannot be seen) is at least this, else ``revolve``."""

REVOLVE_KEEP = 0.6
"""``revolve`` starts from GrabCut's mask plus the pixels of container probability above
this in GrabCut's rows (GrabCut's colour models drop parts of clear glass the network is
sure of; the rows above and below GrabCut's are left out, see :func:`refine`)."""

REVOLVE_GATE = 2.0
"""``revolve`` keeps GrabCut's mask when the completion would more than multiply the area by
this (a track that runs up into the jug or the arm, not a container with a side missed)."""

HAND_BONE_WIDTH = 0.2
"""Width of the hand bones given to the refinements (÷ wrist-to-middle-knuckle length:
about a finger's, narrower than :mod:`perception.occlusion`'s generous occluder)."""

SKIN_REGION_WIDTH = 0.3
""":func:`skin_pixels` looks for the hand's colour on its bones drawn this wide (÷ palm
length; :mod:`perception.occlusion`'s default, a finger and a margin)."""

SKIN_SAMPLE_WIDTH = 0.15
"""... and samples the hand's own colour on its bones drawn this wide (the finger's
middle), where the network does not see the container."""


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


def probability_mask(prob: NDArray[np.float32], track_lowres: NDArray[np.bool_], scale: int,
                     shape: tuple[int, int], threshold: float = 0.4) -> NDArray[np.bool_]:
    """Full-resolution (H, W) mask: a probability map ``prob`` (h, w) at 1/``scale``
    upsampled bilinearly, above ``threshold``, inside the tracked mask dilated by one
    low-res px."""
    big = _upsampled(np.asarray(prob, np.float32), scale, shape)
    return (big > threshold) & _region(track_lowres, scale, shape)


def fine_mask(probs: NDArray[np.float32], track_lowres: NDArray[np.bool_], scale: int,
              shape: tuple[int, int], threshold: float = 0.4) -> NDArray[np.bool_]:
    """:func:`probability_mask` of the container probability (``probs`` (3, h, w))."""
    return probability_mask(probs[1], track_lowres, scale, shape, threshold)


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
                 area_gate: float = 1.6, seed: int = 0,
                 background_hint: NDArray[np.bool_] | None = None,
                 sure_background: NDArray[np.bool_] | None = None,
                 grow_lowres: int = 2) -> NDArray[np.bool_]:
    """GrabCut in a window around the track initialised from the container probability
    (sure object > ``sure_fg`` inside the track, probable object > ``threshold``,
    probable background in the track dilated by ``grow_lowres`` low-res px, sure
    background elsewhere in the window); the window is worked at most ``max_side_px`` on
    its longer side. ``background_hint`` (full-resolution (H, W), e.g. the hands'
    bones): pixels seeded *probable* background whatever the network says (GrabCut's
    colour models still decide them);
    ``sure_background`` (full-resolution (H, W), e.g. :func:`skin_pixels`): pixels seeded
    *sure* background (hard constraints, and samples of the background's colour model).
    Falls back to :func:`fine_mask` when GrabCut's area differs from it (without the
    hinted and sure-background pixels) by more than ``area_gate``×.
    Deterministic (OpenCV's RNG is seeded with ``seed``)."""
    shape = (int(frame_bgr.shape[0]), int(frame_bgr.shape[1]))
    base = fine_mask(probs, track_lowres, scale, shape, threshold)
    region = _region(track_lowres, scale, shape, grow=grow_lowres)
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
    if background_hint is not None:
        hint = cv2.resize(np.asarray(background_hint[y0:y1, x0:x1], np.uint8), size,
                          interpolation=cv2.INTER_NEAREST) > 0
        gc[hint & reg] = cv2.GC_PR_BGD
    if sure_background is not None:
        sure_bg = cv2.resize(np.asarray(sure_background[y0:y1, x0:x1], np.uint8), size,
                             interpolation=cv2.INTER_NEAREST) > 0
        gc[sure_bg] = cv2.GC_BGD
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
    ref = base if background_hint is None else base & ~np.asarray(background_hint, bool)
    if sure_background is not None:
        ref = ref & ~np.asarray(sure_background, bool)
    ratio = (out.sum() + 1) / (ref.sum() + 1)
    if ratio > area_gate or ratio < 1 / area_gate:
        return base
    return out


def _hand_bones(hands_px: NDArray[np.float64] | None, shape: tuple[int, int]
                ) -> NDArray[np.bool_] | None:
    if hands_px is None:
        return None
    from perception.occlusion import hand_occlusion_mask

    kp = np.asarray(hands_px, np.float64)
    if kp.size == 0 or not np.isfinite(kp[..., :2]).any():
        return None
    return hand_occlusion_mask(kp, shape, width_of_palm=HAND_BONE_WIDTH, hull=False)


def _knn_distance(x: NDArray[np.float32], ref: NDArray[np.float32], k: int
                  ) -> NDArray[np.float64]:
    """Mean distance of each row of ``x`` (n, 3) to its ``k`` nearest rows of ``ref``."""
    xf, rf = np.asarray(x, np.float32), np.asarray(ref, np.float32)
    d = xf @ (-2 * rf.T)
    d += (xf * xf).sum(axis=1)[:, None]
    d += (rf * rf).sum(axis=1)[None, :]
    k = min(k, len(ref))
    d.partition(k - 1, axis=1)
    near = np.maximum(d[:, :k], 0.0)
    return np.asarray(np.sqrt(near).mean(axis=1), np.float64)


def skin_pixels(frame_bgr: NDArray[np.uint8], container_prob: NDArray[np.float32],
                hands_px: NDArray[np.float64] | None, low: float = 0.3, sure: float = 0.85,
                region_width: float = SKIN_REGION_WIDTH,
                sample_width: float = SKIN_SAMPLE_WIDTH, k: int = 5, n_samples: int = 400,
                min_samples: int = 20, seed: int = 0) -> NDArray[np.bool_]:
    """The pixels on the hands (H, W) that the network calls container but whose colour is
    the hand's own: the fingers in front of a cup the grip cue painted as container.

    ``container_prob``: the container probability at full resolution (H, W);
    ``hands_px``: the view's 2D hand keypoints (n, 21, 2 or 3) px, NaN = missing. The
    hand's colour is sampled (CIE Lab, at most ``n_samples`` pixels, drawn with
    ``np.random.default_rng(seed)``) on its bones drawn ``sample_width`` palm lengths wide
    where ``container_prob`` < ``low`` (the hand off the container: knuckles, the back of
    the hand); the container's where ``container_prob`` > ``sure`` away from the hands. A
    pixel on the bones drawn ``region_width`` wide with ``container_prob`` ≥ ``low`` is
    returned when the mean Lab distance to its ``k`` nearest hand samples is below that to
    its ``k`` nearest container samples: colour decides, not the keypoints, so a hidden
    thumb the detector draws across the cup (its keypoints on the cup's red) is not taken.
    Empty without hands or with fewer than ``min_samples`` samples of either colour.
    Deterministic; pure."""
    shape = (int(frame_bgr.shape[0]), int(frame_bgr.shape[1]))
    out = np.zeros(shape, bool)
    if hands_px is None:
        return out
    from perception.occlusion import hand_occlusion_mask

    kp = np.asarray(hands_px, np.float64)
    if kp.size == 0 or not np.isfinite(kp[..., :2]).any():
        return out
    prob = np.asarray(container_prob, np.float32)
    region = hand_occlusion_mask(kp, shape, width_of_palm=region_width, hull=False)
    on_hand = hand_occlusion_mask(kp, shape, width_of_palm=sample_width, hull=False)
    near = cv2.dilate(region.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    rng = np.random.default_rng(seed)

    def lab_of(idx: NDArray[np.intp]) -> NDArray[np.float32]:
        if len(idx) == 0:
            return np.zeros((0, 3), np.float32)
        bgr = np.ascontiguousarray(frame_bgr.reshape(-1, 3)[idx].reshape(1, -1, 3))
        return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2LAB).reshape(-1, 3), np.float32)

    def samples(m: NDArray[np.bool_]) -> NDArray[np.float32]:
        idx = np.flatnonzero(m.ravel())
        if len(idx) > n_samples:
            idx = np.sort(rng.choice(idx, n_samples, replace=False))
        return lab_of(idx)

    hand = samples(on_hand & (prob < low))
    cont = samples((prob > sure) & ~near)
    cand = np.flatnonzero((region & (prob >= low)).ravel())
    if len(hand) < min_samples or len(cont) < min_samples or len(cand) == 0:
        return out
    # the same colour gets the same answer: each distinct Lab triple (2-unit steps) once
    q = (lab_of(cand).astype(np.int64) // 2)
    keys, which = np.unique((q[:, 0] << 16) | (q[:, 1] << 8) | q[:, 2], return_inverse=True)
    lab = np.stack([keys >> 16, (keys >> 8) & 255, keys & 255], axis=1).astype(np.float32) * 2
    skin = _knn_distance(lab, hand, k) < _knn_distance(lab, cont, k)
    out.ravel()[cand[skin[which.ravel()]]] = True
    return out


def refine(method: str, frame_bgr: NDArray[np.uint8], probs: NDArray[np.float32],
           track_lowres: NDArray[np.bool_], scale: int, threshold: float = 0.4,
           hands_px: NDArray[np.float64] | None = None, opaque_prob: float | None = None
           ) -> NDArray[np.bool_]:
    """The full-resolution container mask by ``method`` (one of :data:`REFINEMENTS`).

    ``grabcut``: :func:`grabcut_mask` without its thin end rows (:func:`trim_thin_ends`:
    a jug's stream into the cup, a strap on top), its rows' ends snapped to the image's
    edges (:func:`snap_row_ends`); ``revolve``: ``grabcut``'s mask (not
    trimmed) ∪ probability > :data:`REVOLVE_KEEP` in its rows, :func:`trim_thin_ends`,
    :func:`revolve_mask`, :func:`snap_row_ends`; the completion adds no pixel of jug
    probability > 0.5.
    ``hands_px``: the view's 2D hand keypoints (n, 21, 2 or 3) in full-resolution px
    (NaN = missing), or None: both seed their bones probable background in GrabCut;
    ``grabcut`` also seeds their :func:`skin_pixels` sure background (an opaque container
    is never seen through a finger); ``revolve`` treats them as hiding the container and
    keeps the bones out of the completed mask where GrabCut had them out. ``auto``:
    ``grabcut`` for an opaque container (``opaque_prob``, the filling classifier's
    probability of *unknown*, at least :data:`AUTO_OPAQUE`: its colours are its own, and
    the completion would mirror what sticks to it, a strap or the fingers), ``revolve``
    otherwise (clear glass, whose body the network misses) and when ``opaque_prob`` is
    None or NaN."""
    if method == "auto":
        opaque = opaque_prob is not None and bool(np.isfinite(opaque_prob)) \
            and opaque_prob >= AUTO_OPAQUE
        method = "grabcut" if opaque else "revolve"
    if method == "none":
        return fine_mask(probs, track_lowres, scale,
                         (int(frame_bgr.shape[0]), int(frame_bgr.shape[1])), threshold)
    if method == "guided":
        return guided_mask(frame_bgr, probs, track_lowres, scale, threshold)
    if method in ("grabcut", "revolve"):
        shape = (int(frame_bgr.shape[0]), int(frame_bgr.shape[1]))
        bones = _hand_bones(hands_px, shape)
        if method == "grabcut":  # opaque: a skin-coloured pixel is a finger in front
            skin = None if bones is None else skin_pixels(
                frame_bgr, _upsampled(np.asarray(probs[1], np.float32), scale, shape),
                hands_px)
            out = snap_row_ends(frame_bgr, trim_thin_ends(grabcut_mask(
                frame_bgr, probs, track_lowres, scale, threshold, background_hint=bones,
                sure_background=skin)))
            return out if skin is None else out & ~skin
        # revolve (clear glass): a finger *behind* the glass is seen through it and is the
        # container's by the label protocol, so skin is not cut here
        cut = grabcut_mask(frame_bgr, probs, track_lowres, scale, threshold,
                           background_hint=bones)
        if not cut.any():
            return cut
        sure = fine_mask(probs, track_lowres, scale, cut.shape, REVOLVE_KEEP)
        # the sure pixels complete GrabCut's rows sideways, never above or below them: behind
        # a clear glass the table's far edge looks like more glass to the network
        rows = np.flatnonzero(cut.any(axis=1))
        sure[:rows[0]] = False
        sure[rows[-1] + 1:] = False
        src = trim_thin_ends(cut | sure)
        done = snap_row_ends(frame_bgr, revolve_mask(src, bones))
        # the completion takes no pixel the network gives to the jug (pouring into a glass,
        # the jug's spout is on top of it), nor the hands' bones GrabCut had left out
        done &= src | (_upsampled(np.asarray(probs[2], np.float32), scale, cut.shape) <= 0.5)
        if done.sum() > REVOLVE_GATE * src.sum():  # filled something else than a missed side
            return snap_row_ends(frame_bgr, cut)
        return done if bones is None else done & ~(bones & ~cut)
    raise ValueError(f"unknown refinement {method!r}; expected one of {REFINEMENTS}")
