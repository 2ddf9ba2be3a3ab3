"""A container's mask in one frame, the perception path for a single image.

The network's probabilities (:class:`perception.segmentation.ContainerSegmenter`),
combined with the cues a single image has (the hands' grip, :mod:`perception.cues`),
the tracker's initialisation on its candidates (:class:`perception.tracking.ContainerTracker`,
near the hands when given), then one full-resolution refinement of :mod:`perception.refine`
per method. Used by ``handover lode`` and by the real-image evaluations
(:mod:`pipeline.evaluate_real`). A photo cropped tight around one container is far bigger
than the network's working size: :func:`crop_container_masks` places it in a canvas first.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray


def opaque_probability(frame_bgr: NDArray[np.uint8], mask: NDArray[np.bool_],
                       classifier: Any) -> float:
    """The filling classifier's probability of *unknown* (opaque) on the square crop
    around ``mask`` (as perception crops the tracked box); NaN for an empty mask."""
    from perception.filling.model import square_crop
    from replay.schema import FILLING_CLASSES

    ys, xs = np.nonzero(mask)
    if ys.size == 0:
        return float("nan")
    crop = square_crop(frame_bgr, (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1))
    return float(classifier.predict([crop])[0][FILLING_CLASSES.index("unknown")])


def container_masks(frame_bgr: NDArray[np.uint8], segmenter: Any, methods: tuple[str, ...],
                    threshold: float = 0.4, hands_px: NDArray[np.float64] | None = None,
                    cues: frozenset[str] = frozenset(), classifier: Any = None,
                    cpu_ms: dict[str, float] | None = None) -> dict[str, NDArray[np.bool_]]:
    """Container mask of one frame by each refinement method (the perception path of one
    frame: the network's probabilities combined with ``cues`` (:mod:`perception.cues`;
    a single image has no second view, so only ``hands`` applies), tracker
    initialisation — near ``hands_px`` (..., 21, 2) px when given — container part,
    refinement, which also gets ``hands_px``, and for ``auto`` the filling ``classifier``'s
    opaque probability on the network's mask); empty masks when no candidate starts a
    track. ``cpu_ms``, when given, receives each refinement's CPU time (ms; the opaque
    probability of ``auto`` not included)."""
    from perception.pixels import CueCombiner
    from perception.refine import refine
    from perception.tracking import ContainerTracker

    seg = segmenter.segment(frame_bgr)
    if cues and hands_px is not None:
        (seg,) = CueCombiner(cues, None).apply([seg], (hands_px, None))
    track = ContainerTracker(segmenter).update(None, hands_px, seg)
    shape = (int(frame_bgr.shape[0]), int(frame_bgr.shape[1]))
    if track.lost:
        return {m: np.zeros(shape, bool) for m in methods}
    opaque = None
    if "auto" in methods and classifier is not None:
        opaque = opaque_probability(
            frame_bgr, refine("none", frame_bgr, seg.probs, track.mask, seg.scale, threshold),
            classifier)
    out = {}
    for m in methods:
        t0 = time.process_time()
        out[m] = refine(m, frame_bgr, seg.probs, track.mask, seg.scale, threshold, hands_px,
                        opaque)
        if cpu_ms is not None:
            cpu_ms[m] = 1e3 * (time.process_time() - t0)
    return out


CROP_FILL = 0.65
"""Fraction of the canvas height a tight crop around one container takes
(:func:`crop_canvas`). The container is then still larger than in a CCM frame; smaller
fills do worse on the real crops (benchmarks/README.md, "The count under 15 crop
placements")."""


def crop_canvas(crop_bgr: NDArray[np.uint8], fill: float = CROP_FILL, shift: float = 0.0
                ) -> tuple[NDArray[np.uint8], tuple[int, int]]:  # fmt: skip
    """The crop in an edge-replicated 16:9 canvas where it is ``fill`` of the height,
    horizontally centred, or moved right by ``shift`` × the canvas's width (kept inside);
    returns (canvas, (x0, y0) of the crop in it, px)."""
    import cv2

    h, w = crop_bgr.shape[:2]
    ch = int(round(h / fill))
    cw = max(int(round(ch * 16 / 9)), w)
    y0 = (ch - h) // 2
    x0 = min(max((cw - w) // 2 + int(round(shift * cw)), 0), cw - w)
    canvas = cv2.copyMakeBorder(crop_bgr, y0, ch - h - y0, x0, cw - w - x0,
                                cv2.BORDER_REPLICATE)
    return np.asarray(canvas, np.uint8), (x0, y0)


def crop_container_masks(crop_bgr: NDArray[np.uint8], segmenter: Any,
                         methods: tuple[str, ...], hands_px: NDArray[np.float64] | None = None,
                         cues: frozenset[str] = frozenset(), classifier: Any = None,
                         cpu_ms: dict[str, float] | None = None,
                         placement: tuple[float, float] = (CROP_FILL, 0.0)
                         ) -> dict[str, NDArray[np.bool_]]:  # fmt: skip
    """:func:`container_masks` of a tight crop around one container: the crop is placed in
    its edge-replicated canvas (:func:`crop_canvas`, ``placement`` = its fill and shift),
    the masks are cut back to the crop's size; ``hands_px`` are in the crop's px."""
    canvas, (x0, y0) = crop_canvas(crop_bgr, *placement)
    h, w = crop_bgr.shape[:2]
    if hands_px is not None:
        hands_px = np.asarray(hands_px, np.float64) + (x0, y0)
    return {m: p[y0:y0 + h, x0:x0 + w] for m, p in
            container_masks(canvas, segmenter, methods, hands_px=hands_px, cues=cues,
                            classifier=classifier, cpu_ms=cpu_ms).items()}
