"""Container masks per view for the perception runner (:mod:`perception.perceive`).

The tracker's masks at the segmenter's resolution (the pixels helper's
:class:`perception.pixels.PixelStage`) with boxes from the sub-pixel mask
(:func:`fine_box`), or the recording's ground-truth masks (``--masks gt``, an oracle for
the geometry alone); and the full-resolution masks LoDE runs on
(:meth:`ContainerMasker.fine_masks`: the probability upsampled inside the tracked mask,
or refined at the container's edges, :mod:`perception.refine`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from perception.recording import Recording
from perception.refine import probability_mask, refine
from replay.errors import InputError

FloatArray = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class MaskSettings:
    """The masks' part of :class:`perception.perceive.PerceptionConfig` (its fields of the
    same names say what each is; the defaults are that config's)."""

    masks: str
    segmentation_weights: str | None
    cues: str
    fine_boxes: bool
    fine_container_only: bool
    fine_threshold: float
    mask_refine: str | None

    @classmethod
    def of(cls, config: object) -> MaskSettings:
        """The fields of this name from a config object (a ``PerceptionConfig``)."""
        return cls(**{f.name: getattr(config, f.name) for f in dataclasses.fields(cls)})

    def for_footage(self, rec: Recording) -> MaskSettings:
        """These settings with what is unset (``segmentation_weights`` or ``mask_refine``
        None) chosen for the recording's footage (:func:`footage_defaults`)."""
        weights, method = footage_defaults(rec)
        return dataclasses.replace(
            self, segmentation_weights=self.segmentation_weights or str(weights),
            mask_refine=method if self.mask_refine is None else self.mask_refine)


REAL_FOOTAGE_REFINE = "auto"
"""The refinement of LoDE's masks on real footage (GrabCut for an opaque container, its
completion as a solid of revolution for clear glass: :func:`perception.refine.refine`)."""


def footage_defaults(rec: Recording) -> tuple[Path, str]:
    """The segmenter weights and the refinement of LoDE's masks for a recording's footage:
    on our renders the renders-only weights and no refinement (the better volumes there);
    on real footage the weights trained with domain-randomised renders and
    :data:`REAL_FOOTAGE_REFINE` (the best measured on real CCM frames: benchmarks/README.md
    "Fourth round")."""
    from perception.segmentation import DEFAULT_WEIGHTS, REAL_FOOTAGE_WEIGHTS

    if rec.is_render:
        return DEFAULT_WEIGHTS, "none"
    return REAL_FOOTAGE_WEIGHTS, REAL_FOOTAGE_REFINE


def fine_box(prob: NDArray[np.float32], mask: NDArray[np.bool_], scale: int,
             shape: tuple[int, int], threshold: float) -> FloatArray | None:
    """The box (x0, y0, x1, y1, exclusive, full-resolution px) of the fine mask
    :meth:`ContainerMasker.fine_masks` makes — ``prob`` (h, w) at 1/``scale`` upsampled
    bilinearly, above ``threshold``, inside the dilated low-res ``mask`` — computed on the mask's
    region only (plus one low-res pixel for the interpolation): the same box, bit for bit
    (tested), without upsampling the whole frame. None when the fine mask is empty."""
    import cv2

    h, w = shape
    region = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8))
    rows, cols = np.flatnonzero(region.any(axis=1)), np.flatnonzero(region.any(axis=0))
    if rows.size == 0:
        return None
    ph, pw = prob.shape
    r0, r1 = max(rows[0] - 1, 0), min(rows[-1] + 2, ph)
    c0, c1 = max(cols[0] - 1, 0), min(cols[-1] + 2, pw)
    sub = np.ascontiguousarray(prob[r0:r1, c0:c1])
    big = cv2.resize(sub, ((c1 - c0) * scale, (r1 - r0) * scale), interpolation=cv2.INTER_LINEAR)
    reg = np.repeat(np.repeat(region[r0:r1, c0:c1], scale, axis=0), scale, axis=1)
    fine = (big > threshold) & reg.astype(bool)
    fine = fine[: max(h - r0 * scale, 0), : max(w - c0 * scale, 0)]  # the frame's own size
    ys, xs = np.flatnonzero(fine.any(axis=1)), np.flatnonzero(fine.any(axis=0))
    if ys.size == 0:
        return None
    x0, y0 = c0 * scale, r0 * scale
    return np.array([x0 + xs[0], y0 + ys[0], x0 + xs[-1] + 1, y0 + ys[-1] + 1], np.float64)


class ContainerMasker:
    """Container masks per view for the perception runner: the pixels helper's tracker
    (with sub-pixel boxes, :func:`fine_box`), or the recording's ground-truth masks; and
    the full-resolution masks LoDE runs on (:meth:`fine_masks`)."""

    def __init__(self, rec: Recording, config: MaskSettings) -> None:
        config = config.for_footage(rec)
        self.settings = config
        """The settings in use: unset ones chosen for the footage (:func:`footage_defaults`)."""
        self.mode = config.masks
        if self.mode == "gt":
            if rec.ground_truth_path is None:
                raise InputError(f"{rec.recording_id}: --masks gt needs a ground-truth file")
            self.packed = np.load(rec.ground_truth_path)["container_masks"]
            self.width = rec.width_px
        else:
            from perception.pixels import PixelStage, parse_cues
            from perception.segmentation import ContainerSegmenter

            seg = ContainerSegmenter.load(str(config.segmentation_weights))
            try:
                cues = parse_cues(config.cues)
            except ValueError as exc:
                raise InputError(f"--cues {config.cues!r}: {exc}") from None
            projs = (rec.calibrations[0].projection, rec.calibrations[1].projection)
            # filling is classified by the runner
            self.stage = PixelStage(seg, None, cues=cues, projections=projs)
        self.fine_boxes = config.fine_boxes
        self.container_only = config.fine_container_only
        self.threshold = config.fine_threshold
        self.refine = str(config.mask_refine)
        self.shape = (rec.height_px, rec.width_px)

    def step(
        self, f: int, imgs: tuple[NDArray[np.uint8], NDArray[np.uint8]], kp: FloatArray
    ) -> tuple[FloatArray, list[NDArray[np.bool_] | None], tuple[bool, bool], tuple[bool, bool],
               tuple[float, float], int]:  # fmt: skip
        boxes = np.full((2, 4), np.nan)
        masks: list[NDArray[np.bool_] | None] = [None, None]
        if self.mode == "gt":
            lost = [True, True]
            if f < len(self.packed):
                for v in range(2):
                    m = np.unpackbits(self.packed[f, v], axis=-1, count=self.width).astype(bool)
                    rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
                    if rows.size:
                        boxes[v] = [cols[0], rows[0], cols[-1] + 1, rows[-1] + 1]
                        masks[v], lost[v] = m, False
            return boxes, masks, (lost[0], lost[1]), (False, False), (1.0, 1.0), 1
        out = self.stage.step(imgs[0], imgs[1], (kp[0, ..., :2], kp[1, ..., :2]))
        self._segs = out.segmentations
        res = out.tracks
        for v, r in enumerate(res):
            boxes[v] = r.box_px
            masks[v] = None if r.lost else r.mask
        if self.fine_boxes and int(res[0].scale) > 1:
            # boxes from the sub-pixel (bilinear) mask: 1/scale quantisation would cost ~mm
            for v, low in enumerate(masks):
                if low is not None:
                    prob = self._segs[v].probs[1] if self.container_only else \
                        self._segs[v].object_prob
                    fb = fine_box(prob, low, int(res[0].scale), self.shape, self.threshold)
                    if fb is not None:
                        boxes[v] = fb
        return (
            boxes, masks, (res[0].lost, res[1].lost), (res[0].reinitialised, res[1].reinitialised),
            (float(res[0].score), float(res[1].score)), int(res[0].scale),
        )  # fmt: skip

    def fine_masks(
        self, masks: list[NDArray[np.bool_] | None], scale: int, shape: tuple[int, int],
        imgs: tuple[NDArray[np.uint8], NDArray[np.uint8]] | None = None,
        hands_px: FloatArray | None = None, opaque_probs: FloatArray | None = None,
    ) -> tuple[list[NDArray[np.bool_] | None], int]:
        """Full-resolution masks for LoDE: the segmenter's object probability upsampled
        bilinearly and thresholded (``fine_threshold``) inside the dilated tracked mask;
        with the frames ``imgs`` and ``mask_refine`` set, refined at the container's
        edges instead (:func:`perception.refine.refine`, container probability; given
        the frame's 2D hands ``hands_px`` (2 views, 2 hands, 21, 3) px and the filling
        classifier's per-view probability of *unknown* ``opaque_probs`` (2,), the
        refinement sees each view's hands and, for ``auto``, whether it is opaque)."""
        if self.mode == "gt" or scale == 1:
            return masks, scale
        if imgs is not None and self.refine != "none" and self.container_only:
            refined: list[NDArray[np.bool_] | None] = []
            for v, m in enumerate(masks):
                r = None if m is None else refine(
                    self.refine, imgs[v], self._segs[v].probs, m, scale, self.threshold,
                    None if hands_px is None else np.asarray(hands_px)[v],
                    None if opaque_probs is None else float(opaque_probs[v]))
                refined.append(r if r is not None and r.any() else None)
            return refined, 1

        out: list[NDArray[np.bool_] | None] = []
        for v, m in enumerate(masks):
            if m is None:
                out.append(None)
                continue
            prob = self._segs[v].probs[1] if self.container_only else self._segs[v].object_prob
            fine = probability_mask(prob, m, scale, shape, self.threshold)
            out.append(fine if fine.any() else None)
        return out, 1
