"""The pixel stages for one stereo pair: segment both views, track, classify, fuse.

A convenience wrapper the pipeline can call once per frame pair (it owns no
I/O and logs nothing): both views are segmented in one forward pass
(:class:`perception.segmentation.ContainerSegmenter`), each view has its own
:class:`perception.tracking.ContainerTracker`, the tracked boxes are cropped
(:func:`perception.filling.model.square_crop`) and classified in one batch
(:class:`perception.filling.model.FillingClassifier`), and the two views'
probabilities are fused with the previous status (:func:`perception.filling.fuse`).
With ``cues`` set, the network's probabilities are first combined with the
appearance-independent cues of :mod:`perception.cues` (the holding hand's grip, the
table plane and the two calibrated views' consistency; ``projections`` needed for the
last two) before the candidates are extracted and tracked.

>>> stage = PixelStage.load_default()                          # doctest: +SKIP
>>> out = stage.step(view1_bgr, view2_bgr)                      # doctest: +SKIP
>>> out.tracks[0].box_px, out.fused_probs.argmax()              # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from perception.cues import (
    CueParams,
    StereoCue,
    container_grip,
    fuse_cues,
    hand_pixels,
    workspace_support,
)
from perception.filling.fusion import fuse
from perception.filling.model import FillingClassifier, square_crop
from perception.occlusion import hand_occlusion_mask
from perception.segmentation import ContainerSegmenter, Segmentation, candidates_from_probs
from perception.tracking import ContainerTracker, TrackerParams, TrackResult
from replay.schema import FILLING_CLASSES

MIN_CROP_AREA_PX = 200.0
"""Tracked masks smaller than this (full-resolution px) are not classified."""
CUES = ("hands", "stereo", "table")
"""Names of the cues :class:`PixelStage` can use (``stereo`` includes the table plane)."""
FloatArray = NDArray[np.float64]


def parse_cues(text: str) -> frozenset[str]:
    """``"hands,stereo"`` → the set of cue names; ``""``/``"none"`` → none.
    :class:`ValueError` naming the unknown ones, or for a list of no names (``","``)."""
    if text.strip() in ("", "none"):
        return frozenset()
    tokens = [t.strip() for t in text.split(",") if t.strip()]
    names = frozenset(tokens) - {"none"}
    if not tokens:
        raise ValueError("no cue named; give a comma-separated subset of "
                         f"{', '.join(CUES)}, or none")
    bad = sorted(names - set(CUES))
    if bad:
        raise ValueError(f"unknown cue(s) {', '.join(bad)}; expected a comma-separated "
                         f"subset of {', '.join(CUES)} or none")
    return names


class CueCombiner:
    """Applies the cues of :mod:`perception.cues` to both views' segmentations of a pair
    (stateless apart from the epipolar lookups, built on first use per frame size)."""

    def __init__(self, cues: frozenset[str], projections: tuple[FloatArray, FloatArray] | None,
                 params: CueParams | None = None) -> None:
        self.cues = cues
        self.projections = projections
        self.params = params or CueParams()
        self._stereo: StereoCue | None = None
        self._table: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None

    def apply(self, segs: list[Segmentation],
              hands_px: tuple[FloatArray | None, FloatArray | None]) -> list[Segmentation]:
        """The segmentations with cue-combined probabilities and their candidates."""
        fused = self.combine([sg.probs for sg in segs], segs[0].scale, hands_px)
        return [sg if p is None else
                Segmentation(p, sg.scale, sg.frame_shape, candidates_from_probs(p, sg.scale))
                for sg, p in zip(segs, fused, strict=True)]

    def combine(self, probs: list[NDArray[np.float32]], scale: int,
                hands_px: tuple[FloatArray | None, FloatArray | None]
                ) -> list[NDArray[np.float32] | None]:
        """The network's probabilities (3, h, w) of each view at 1/``scale`` combined with
        the cues (:func:`perception.cues.fuse_cues`); None where no cue applies (the
        probabilities stay as they are)."""
        shape = (int(probs[0].shape[1]), int(probs[0].shape[2]))
        c = self.params
        object_probs = [np.asarray(p[1] + p[2], np.float32) for p in probs]
        grips: list[NDArray[np.float32] | None] = [None, None]
        own: list[NDArray[np.bool_] | None] = [None, None]
        unknown: list[NDArray[np.bool_] | None] = [None, None]
        for v, hp in enumerate(hands_px):
            if hp is None or not np.isfinite(np.asarray(hp, np.float64)).any():
                continue
            kp = np.asarray(hp, np.float64)
            if "hands" in self.cues:
                grips[v] = container_grip(probs[v], kp, scale, c.grip_sigma_palm,
                                          c.grip_elongation)
                if c.hand_suppress > 0:
                    own[v] = hand_pixels(kp, shape, scale, c.finger_width_of_palm)
            if "stereo" in self.cues and self.projections is not None:
                low = kp.reshape(-1, 21, kp.shape[-1])[..., :2] / scale
                unknown[v] = hand_occlusion_mask(low, shape)
        supports: tuple[NDArray[np.float32] | None, NDArray[np.float32] | None] = (None, None)
        if self.projections is not None and len(probs) == 2:
            if "stereo" in self.cues:
                if self._stereo is None or self._stereo.shape_lowres != shape:
                    self._stereo = StereoCue.build(self.projections, shape, scale, c)
                supports = self._stereo.supports(
                    (object_probs[0], object_probs[1]), (unknown[0], unknown[1]))
            elif "table" in self.cues:
                if self._table is None or self._table[0].shape != shape:
                    self._table = (workspace_support(self.projections[0], shape, scale,
                                                     c.workspace),
                                   workspace_support(self.projections[1], shape, scale,
                                                     c.workspace))
                supports = self._table
        return [None if grips[v] is None and supports[v] is None else
                fuse_cues(p, grips[v], supports[v], c, own[v]) for v, p in enumerate(probs)]


@dataclasses.dataclass(frozen=True)
class PixelFrame:
    """Results of one stereo pair: per-view tracks and filling probabilities (2, 8)
    (NaN rows where a view had no usable crop), the fused probabilities (8,) and the
    segmentations (for logging masks/candidates)."""

    tracks: tuple[TrackResult, TrackResult]
    view_probs: NDArray[np.float64]
    fused_probs: NDArray[np.float64]
    segmentations: tuple[Segmentation, Segmentation]

    @property
    def decision(self) -> str:
        """Fused filling class."""
        return FILLING_CLASSES[int(np.argmax(self.fused_probs))]


class PixelStage:
    """Stateful per-recording runner (trackers and fusion state); deterministic."""

    def __init__(self, segmenter: ContainerSegmenter, classifier: FillingClassifier | None,
                 params: TrackerParams | None = None, cues: frozenset[str] = frozenset(),
                 projections: tuple[FloatArray, FloatArray] | None = None,
                 cue_params: CueParams | None = None) -> None:
        self.segmenter = segmenter
        self.classifier = classifier
        self.cues = CueCombiner(cues, projections, cue_params) if cues else None
        self.trackers = (ContainerTracker(segmenter, params), ContainerTracker(segmenter, params))
        self._fused: NDArray[np.float64] | None = None

    @classmethod
    def load_default(cls, params: TrackerParams | None = None) -> PixelStage:
        """With the committed segmentation and filling weights."""
        return cls(ContainerSegmenter.load_default(), FillingClassifier.load_default(), params)

    def reset(self) -> None:
        """Start a new recording."""
        for t in self.trackers:
            t.reset()
        self._fused = None

    def step(self, view1_bgr: NDArray[np.uint8], view2_bgr: NDArray[np.uint8],
             hands_px: tuple[NDArray[np.float64] | None, NDArray[np.float64] | None]
             = (None, None)) -> PixelFrame:
        """Process one stereo pair (full-resolution BGR frames of one size); ``hands_px``
        per view: 2D hand keypoints (..., 2) px, NaN = missing, or None."""
        if self.cues is None:
            segs = self.segmenter.segment_batch([view1_bgr, view2_bgr])
        else:  # the candidates of the combined probabilities only
            raw = self.segmenter.probabilities([view1_bgr, view2_bgr])
            scale = self.segmenter.scale_of(view1_bgr)
            shape = (int(view1_bgr.shape[0]), int(view1_bgr.shape[1]))
            fused = self.cues.combine(list(raw), scale, hands_px)
            maps = [r if f is None else f for r, f in zip(raw, fused, strict=True)]
            segs = [Segmentation(m, scale, shape, candidates_from_probs(m, scale))
                    for m in maps]
        tracks = tuple(t.update(None, hands_px[i], segmentation=segs[i])
                       for i, t in enumerate(self.trackers))
        probs = np.full((2, len(FILLING_CLASSES)), np.nan)
        if self.classifier is not None:
            frames = (view1_bgr, view2_bgr)
            use = [i for i, tr in enumerate(tracks) if not tr.lost
                   and tr.area_px >= MIN_CROP_AREA_PX]
            if use:
                crops = [square_crop(frames[i], tracks[i].box_px) for i in use]
                probs[use] = self.classifier.predict(crops)
        self._fused = fuse(self._fused, probs[0], probs[1])
        return PixelFrame((tracks[0], tracks[1]), probs, self._fused, (segs[0], segs[1]))
