"""Mask tracking of the container in one view, on the segmenter's pixels.

:class:`ContainerTracker` (one per view) is initialised by the detector
(:mod:`perception.segmentation`) and then follows the object by mask
overlap between frames, like a real mask tracker:

- each frame the *object* map (container or jug) is split into connected
  components; the track continues on the component that overlaps the
  previous mask most (IoU after shifting the previous mask by the last
  motion), so when the jug passes in front of the container the two merge
  into one blob and, when they separate, the track can stay on the jug —
  the failure the diagnosis looks for. Nothing here knows the ground truth;
- the tracker re-initialises from the detector when it loses the target: no
  overlapping component, a jump of the centre larger than ``max_jump``
  (fraction of the frame diagonal), an area change beyond ``max_area_ratio``,
  or a container-likeness score below ``min_score`` for ``patience``
  consecutive frames;
- the track state is the whole component (so a merged container+jug blob is
  followed as one object), but the mask reported is its part the network
  calls container (:func:`container_part`), unless that part is tiny — then
  the whole component is reported: a track locked onto the jug shows the jug;
- a container split into pieces by the gripping hand is put back together
  (:func:`merge_parts`: container-like parts stacked vertically);
- initialisation picks the candidate with the best container score, favouring
  candidates near the hands (when their 2D keypoints are given) and near the
  image centre, and avoiding blobs on the image border and specks smaller than
  ``min_init_area`` of the frame (the view stays lost until a real candidate shows).

Deterministic: the same frames give the same tracks.

>>> tracker = ContainerTracker(ContainerSegmenter.load_default())   # doctest: +SKIP
>>> for frame in frames:                                            # doctest: +SKIP
...     r = tracker.update(frame, hands_px=None)
...     r.box_px, r.lost, r.reinitialised
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.segmentation import (
    Candidate,
    ContainerSegmenter,
    Segmentation,
    box_of_mask,
    upsample_mask,
)


@dataclasses.dataclass(frozen=True)
class TrackResult:
    """The tracked container in one frame of one view.

    ``mask``: bool (h, w) at 1/``scale`` of the frame (empty when lost), see
    :meth:`full_mask`; ``box_px``: x0, y0, x1, y1 full-resolution px (NaN when
    lost); ``score``: container-likeness of the tracked mask (0..1);
    ``reinitialised``: the detector (re)started the track at this frame;
    ``lost``: no target in this frame.
    """

    mask: NDArray[np.bool_]
    box_px: NDArray[np.float64]
    score: float
    reinitialised: bool
    lost: bool
    scale: int = 1
    reason: str = ""  # why the previous track was dropped ("jump", "area", "score", "none")

    def full_mask(self, shape: tuple[int, int]) -> NDArray[np.bool_]:
        """The mask at full resolution (H, W)."""
        return upsample_mask(self.mask, self.scale, shape)

    @property
    def area_px(self) -> float:
        """Mask area in full-resolution pixels."""
        return float(self.mask.sum()) * self.scale * self.scale

    @property
    def centre_px(self) -> NDArray[np.float64]:
        """Box centre (x, y), full-resolution px (NaN when lost)."""
        b = self.box_px
        return np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])


@dataclasses.dataclass(frozen=True)
class TrackerParams:
    """Tracker thresholds (see the module docstring)."""

    min_iou: float = 0.1
    max_jump: float = 0.12  # centre jump / frame diagonal
    max_area_ratio: float = 3.0
    min_score: float = 0.35
    patience: int = 8  # frames of low score before re-initialising
    min_init_score: float = 0.45
    min_init_area: float = 0.001  # fraction of the frame a candidate must cover to start a
    # track on (a container at CCM distance covers ~0.3-2 %; specks and a glass foot
    # showing below the fingers cover less — starting on them loses the container for good)
    merge_score: float = 0.5  # parts this container-like are merged (a container split by a hand)
    merge_gap: float = 0.6  # max vertical gap between parts, fraction of the main part's height
    hand_weight: float = 0.5  # how much nearness to a hand counts at initialisation
    centre_weight: float = 0.2  # how much nearness to the image centre counts (fixed
    # cameras aimed at the action)


def iou(a: NDArray[np.bool_], b: NDArray[np.bool_]) -> float:
    """Intersection over union of two bool masks of one shape (0 when both empty)."""
    inter = np.logical_and(a, b).sum()
    union = np.logical_or(a, b).sum()
    return float(inter / union) if union else 0.0


def iou_with_candidate(a: NDArray[np.bool_], a_area: int, c: Candidate) -> float:
    """:func:`iou` of mask ``a`` (``a_area`` pixels) and a candidate's low-res mask, the
    intersection counted inside the candidate's box only (the same value: integer counts;
    the cost is the candidate's area, not the frame's)."""
    x0, y0, x1, y1 = (int(v) // c.scale for v in c.box_px)
    box = (slice(y0, y1), slice(x0, x1))
    inter = int(np.count_nonzero(a[box] & c.mask_lowres[box]))
    union = a_area + int(round(c.area_px)) // (c.scale * c.scale) - inter
    return float(inter / union) if union else 0.0


def shift_mask(mask: NDArray[np.bool_], dx: float, dy: float) -> NDArray[np.bool_]:
    """Translate a mask by (dx, dy) pixels (integer-rounded, zero fill)."""
    dx, dy = int(round(dx)), int(round(dy))
    if dx == 0 and dy == 0:
        return mask
    m = np.array([[1, 0, dx], [0, 1, dy]], np.float32)
    out = cv2.warpAffine(mask.astype(np.uint8), m, (mask.shape[1], mask.shape[0]),
                         flags=cv2.INTER_NEAREST, borderValue=0)
    shifted: NDArray[np.bool_] = np.asarray(out).astype(bool)
    return shifted


def merge_parts(main: Candidate, candidates: tuple[Candidate, ...],
                params: TrackerParams) -> NDArray[np.bool_]:
    """Mask of ``main`` plus the container-like parts stacked with it: a hand gripping a
    container splits its mask into pieces above and below the fingers. A part is merged
    when ``main`` and the part both have score >= ``merge_score``, their x-ranges overlap
    by half the narrower width and the vertical gap is below ``merge_gap`` × the height
    of the taller of the two (so a track that is on the small piece — a glass's foot
    below the fingers — still finds the bowl above them). A jug-like main part (low
    score) merges nothing. Pure function."""
    mask = main.mask_lowres
    if main.score < params.merge_score:
        return mask
    x0, y0, x1, y1 = main.box_px
    h = y1 - y0
    out = mask.copy()
    for c in candidates:
        if c is main or c.score < params.merge_score:
            continue
        cx0, cy0, cx1, cy1 = c.box_px
        overlap = min(x1, cx1) - max(x0, cx0)
        gap = max(cy0 - y1, y0 - cy1, 0.0)
        if overlap >= 0.5 * min(x1 - x0, cx1 - cx0) and gap <= params.merge_gap * max(h, cy1 - cy0):
            out |= c.mask_lowres
    return out


def container_part(mask: NDArray[np.bool_], probs: NDArray[np.float32],
                   min_fraction: float = 0.25) -> NDArray[np.bool_]:
    """The pixels of a tracked mask the network calls container rather than jug
    (``probs`` (3, h, w)); the whole mask when that part is below ``min_fraction`` of
    it (the track is on something the network does not call container: it is reported
    as it is, e.g. the jug the track has locked onto). Pure function."""
    part = mask & (probs[1] >= probs[2])
    return part if part.sum() >= min_fraction * max(int(mask.sum()), 1) else mask


def init_score(c: Candidate, frame_shape: tuple[int, int],
               hands_px: NDArray[np.float64] | None, params: TrackerParams) -> float:
    """How good a candidate is to start a track on: container score, plus nearness to
    the nearest hand keypoint (px, NaN = missing) and to the image centre."""
    h, w = frame_shape
    diag = float(np.hypot(h, w))
    s = c.score
    if hands_px is not None:
        pts = np.asarray(hands_px, np.float64).reshape(-1, 2)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts):
            d = float(np.min(np.linalg.norm(pts - c.centre_px, axis=1))) / diag
            s += params.hand_weight * max(0.0, 1.0 - d / 0.25) * 0.5
    off = float(np.linalg.norm(c.centre_px - [w / 2, h / 2])) / (diag / 2)
    s += params.centre_weight * max(0.0, 1.0 - off) * 0.5
    return s


def touches_border(c: Candidate, frame_shape: tuple[int, int], margin_px: float = 2.0) -> bool:
    """True when the candidate's box touches the image border (within ``margin_px`` × scale):
    a container the cameras are aimed at is inside the frame; blobs at the border are
    mostly padding artefacts of the network."""
    h, w = frame_shape
    m = margin_px * c.scale
    x0, y0, x1, y1 = c.box_px
    return bool(x0 <= m or y0 <= m or x1 >= w - m or y1 >= h - m)


class ContainerTracker:
    """Tracks the container in one view; call :meth:`update` once per frame."""

    def __init__(self, segmenter: ContainerSegmenter | None = None,
                 params: TrackerParams | None = None) -> None:
        self.segmenter = segmenter
        self.params = params or TrackerParams()
        self.reset()

    def reset(self) -> None:
        """Forget the track (the next update re-initialises)."""
        self._mask: NDArray[np.bool_] | None = None
        self._centre: NDArray[np.float64] | None = None
        self._velocity = np.zeros(2)
        self._area = 0.0
        self._low = 0

    def update(self, frame_bgr: NDArray[np.uint8] | None,
               hands_px: NDArray[np.float64] | None = None,
               segmentation: Segmentation | None = None) -> TrackResult:
        """Track in the next frame. ``hands_px``: 2D hand keypoints of this view (any shape
        ending in 2, px, NaN = missing); ``segmentation``: a precomputed
        :class:`Segmentation` of the frame (then ``frame_bgr`` may be None)."""
        if segmentation is None:
            if frame_bgr is None or self.segmenter is None:
                raise ValueError("ContainerTracker.update: need a frame and a segmenter, "
                                 "or a segmentation")
            segmentation = self.segmenter.segment(frame_bgr)
        return self._step(segmentation, hands_px)

    # ------------------------------------------------------------------ internals
    def _lost(self, seg: Segmentation, reason: str) -> TrackResult:
        self.reset()
        h, w = seg.probs.shape[1:]
        return TrackResult(np.zeros((h, w), bool), np.full(4, np.nan), 0.0, False, True,
                           seg.scale, reason)

    def _start(self, seg: Segmentation, hands_px: NDArray[np.float64] | None,
               reason: str) -> TrackResult:
        p = self.params
        h, w = seg.frame_shape
        min_area = p.min_init_area * h * w
        ok = [c for c in seg.candidates
              if c.score >= p.min_init_score and c.area_px >= min_area]  # fmt: skip
        inside = [c for c in ok if not touches_border(c, seg.frame_shape)]
        scored = [(init_score(c, seg.frame_shape, hands_px, p), i, c)
                  for i, c in enumerate(inside)]
        if not scored:
            return self._lost(seg, reason)
        _, _, best = max(scored, key=lambda t: (t[0], -t[1]))
        mask = merge_parts(best, seg.candidates, p)
        self._accept(mask, seg, first=True)
        score = float(seg.probs[1][mask].mean())
        out = container_part(mask, seg.probs)
        return TrackResult(out, box_of_mask(out, seg.scale), score, True, False,
                           seg.scale, reason)

    def _accept(self, mask: NDArray[np.bool_], seg: Segmentation, first: bool) -> None:
        ys, xs = np.nonzero(mask)
        centre = np.array([xs.mean(), ys.mean()]) * seg.scale
        if not first and self._centre is not None:
            self._velocity = 0.5 * self._velocity + 0.5 * (centre - self._centre)
        else:
            self._velocity = np.zeros(2)
            self._low = 0
        self._mask, self._centre = mask, centre
        area = float(mask.sum())
        self._area = area if first else 0.7 * self._area + 0.3 * area

    def _step(self, seg: Segmentation, hands_px: NDArray[np.float64] | None) -> TrackResult:
        p = self.params
        if self._mask is None or self._centre is None:
            return self._start(seg, hands_px, "none")
        prev = shift_mask(self._mask, *(self._velocity / seg.scale))
        best, best_iou = None, 0.0
        prev_area = int(np.count_nonzero(prev))
        for c in seg.candidates:
            v = iou_with_candidate(prev, prev_area, c)
            if v > best_iou:
                best, best_iou = c, v
        if best is None or best_iou < p.min_iou:
            self.reset()
            return self._start(seg, hands_px, "overlap")
        mask = merge_parts(best, seg.candidates, p)
        ys, xs = np.nonzero(mask)
        centre = np.array([xs.mean(), ys.mean()]) * seg.scale
        diag = float(np.hypot(*seg.frame_shape))
        jump = float(np.linalg.norm(centre - (self._centre + self._velocity))) / diag
        ratio = float(mask.sum()) / max(self._area, 1.0)
        if jump > p.max_jump:
            self.reset()
            return self._start(seg, hands_px, "jump")
        if ratio > p.max_area_ratio or ratio < 1.0 / p.max_area_ratio:
            self.reset()
            return self._start(seg, hands_px, "area")
        score = float(seg.probs[1][mask].mean())
        self._low = self._low + 1 if score < p.min_score else 0
        if self._low >= p.patience:
            self.reset()
            return self._start(seg, hands_px, "score")
        low = self._low
        self._accept(mask, seg, first=False)
        self._low = low
        out = container_part(mask, seg.probs)
        return TrackResult(out, box_of_mask(out, seg.scale), score, False, False, seg.scale)
