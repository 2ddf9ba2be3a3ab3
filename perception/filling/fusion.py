"""Fusion of per-view filling probabilities across views and time (DESIGN §4–5).

The classifier gives, per frame and view, probabilities over the 8 classes of
``replay.schema.FILLING_CLASSES`` (empty, pasta50, pasta90, rice50, rice90,
water50, water90, unknown). :func:`fuse` is one recursive Bayes step::

    prior_next = prev @ TRANSITION          (rows previous -> columns next)
    post       = prior_next * p_view1 * p_view2
    probs      = post / sum(post)

starting from :data:`INITIAL` (equal probability for *empty* and *unknown*).

>>> import numpy as np
>>> p = fuse(None, np.full(8, 1 / 8), np.full(8, 1 / 8))
>>> [round(float(x), 3) for x in p]
[0.101, 0.133, 0.0, 0.133, 0.0, 0.133, 0.0, 0.5]
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from replay.schema import FILLING_CLASSES

FloatArray = NDArray[np.float64]
N_CLASSES = len(FILLING_CLASSES)


def _raw_transition() -> FloatArray:
    idx = {c: i for i, c in enumerate(FILLING_CLASSES)}
    t = np.zeros((N_CLASSES, N_CLASSES))
    t[idx["empty"], idx["empty"]] = 0.25
    for kind in ("pasta", "rice", "water"):
        half, full = idx[f"{kind}50"], idx[f"{kind}90"]
        t[idx["empty"], half] = 0.33
        t[half, idx["empty"]] = 0.25
        t[half, half] = 0.33
        t[half, full] = 0.5
        t[full, half] = 0.33
        t[full, full] = 0.5
    t[idx["unknown"], idx["unknown"]] = 1.0
    return t


TRANSITION_RAW: FloatArray = _raw_transition()
"""The reference code's transition weights exactly as DESIGN §5 lists them
(rows previous -> columns next). Its rows do not sum to 1 (empty 1.24,
X50 1.08, X90 0.83, unknown 1.0)."""

TRANSITION: FloatArray = TRANSITION_RAW / TRANSITION_RAW.sum(axis=1, keepdims=True)
""":data:`TRANSITION_RAW` with each row normalised to 1, the matrix :func:`fuse`
uses: with the raw rows a previous *empty* would carry 1.24/0.83 times the
weight of a previous *X90* into the next prior, a bias toward leaving empty
that the paper does not intend. The zero pattern (which changes are
possible) is the reference's."""

INITIAL: FloatArray = np.zeros(N_CLASSES)
INITIAL[FILLING_CLASSES.index("empty")] = 0.5
INITIAL[FILLING_CLASSES.index("unknown")] = 0.5

FLOOR = 1e-6
"""Smallest probability a view's prediction or the fused result may hold:
one over-confident frame (a 0 from the network) must not rule a class out
forever, and long sequences must not underflow."""


def _clean(p: FloatArray | None, name: str) -> FloatArray | None:
    if p is None:
        return None
    arr = np.asarray(p, dtype=np.float64).reshape(-1)
    if arr.shape != (N_CLASSES,):
        raise ValueError(f"fuse: {name} has shape {arr.shape}, expected ({N_CLASSES},)")
    if not np.all(np.isfinite(arr)):
        return None  # no prediction in this view (no crop, lost track)
    arr = np.clip(arr, FLOOR, None)
    probs: NDArray[np.float64] = arr / arr.sum()
    return probs


def fuse(
    prev_probs: FloatArray | None,
    probs_view1: FloatArray | None,
    probs_view2: FloatArray | None,
    transition: FloatArray = TRANSITION,
) -> FloatArray:
    """One fusion step: fused probabilities (8,) summing to 1.

    ``prev_probs`` is the previous fused result (None at the first frame: the
    step starts from :data:`INITIAL`). A view given as None or with any NaN
    (no crop in that view) is left out of the product. Each view's
    probabilities are floored at :data:`FLOOR` and renormalised; the result
    is floored at :data:`FLOOR` and renormalised too. Pure function.
    """
    prev = INITIAL if prev_probs is None else _clean(prev_probs, "prev_probs")
    if prev is None:
        prev = INITIAL
    post = prev @ np.asarray(transition, dtype=np.float64)
    for name, view in (("probs_view1", probs_view1), ("probs_view2", probs_view2)):
        cleaned = _clean(view, name)
        if cleaned is not None:
            post = post * cleaned
    total = post.sum()
    if not np.isfinite(total) or total <= 0.0:
        post = prev @ np.asarray(transition, dtype=np.float64)
        total = post.sum()
    post = np.clip(post / total, FLOOR, None)
    return np.asarray(post / post.sum(), dtype=np.float64)


def fuse_sequence(
    probs_view1: FloatArray, probs_view2: FloatArray, transition: FloatArray = TRANSITION
) -> FloatArray:
    """Fuse a whole sequence: (T, 8) per view (NaN rows = no prediction) -> (T, 8)."""
    p1 = np.asarray(probs_view1, dtype=np.float64)
    p2 = np.asarray(probs_view2, dtype=np.float64)
    if p1.shape != p2.shape or p1.ndim != 2 or p1.shape[1] != N_CLASSES:
        raise ValueError(f"fuse_sequence: shapes {p1.shape} and {p2.shape}, expected (T, 8)")
    out = np.empty_like(p1)
    prev: FloatArray | None = None
    for t in range(p1.shape[0]):
        prev = fuse(prev, p1[t], p2[t], transition)
        out[t] = prev
    return out


def decision(probs: FloatArray) -> str:
    """The class name with the largest fused probability."""
    return FILLING_CLASSES[int(np.argmax(np.asarray(probs)))]


def recording_probs(fused: FloatArray, tail_fraction: float = 1.0 / 3.0) -> FloatArray:
    """One filling estimate for a whole recording: the mean of the fused probabilities
    (T, 8) over the last ``tail_fraction`` of the frames (at least one), renormalised.

    The recursive fusion is a per-frame status that reacts within a few frames (the
    transition matrix lets X90 fall back to X50 at every step), so its last frame alone
    is as noisy as a handful of crops; the content is settled once pouring is over, so
    averaging the status over the end of the recording is the steadier summary. NaN
    rows are ignored; all-NaN gives :data:`INITIAL`. Pure function.
    """
    arr = np.asarray(fused, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != N_CLASSES:
        raise ValueError(f"recording_probs: shape {arr.shape}, expected (T, {N_CLASSES})")
    if not 0.0 < tail_fraction <= 1.0:
        raise ValueError(f"recording_probs: tail_fraction {tail_fraction} not in (0, 1]")
    n = max(1, int(np.ceil(arr.shape[0] * tail_fraction)))
    tail = arr[-n:]
    tail = tail[np.all(np.isfinite(tail), axis=1)]
    if tail.shape[0] == 0:
        return INITIAL.copy()
    mean = tail.mean(axis=0)
    return np.asarray(mean / mean.sum(), dtype=np.float64)
