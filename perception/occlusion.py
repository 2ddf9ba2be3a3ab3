"""Pixels the hands cover in a view, drawn from their 2D keypoints.

LoDE (:func:`perception.lode.estimate`) treats these pixels as "unknown"
rather than "not container": a hand across a glass hides its silhouette
there without refuting it. The region is drawn generously — the convex hull of
the hand's keypoints (a gripping hand wraps the container: the palm and the
gaps between fingers hide it as well) and a thick segment along every bone of
the 21-keypoint skeleton — because an occluder drawn too small cuts the
container where the hand overlaps it, while one drawn too large only makes
LoDE interpolate a few more heights.

The thickness scales with the hand's size in the image (wrist to middle
knuckle), so the same rule works at 640×360 and 1280×720 and at any distance.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from replay.schema import HAND_SKELETON

FloatArray = NDArray[np.float64]
WRIST, MIDDLE_MCP = 0, 9
BONE_WIDTH_OF_PALM = 0.3
"""Segment width ÷ wrist-to-middle-knuckle length (fingers are ~0.2 of it; the margin
covers the detector's pixel noise)."""
MIN_CONFIDENCE = 0.2


def hand_occlusion_mask(
    keypoints_px: FloatArray,
    shape: tuple[int, int],
    min_confidence: float = MIN_CONFIDENCE,
    width_of_palm: float = BONE_WIDTH_OF_PALM,
    hull: bool = True,
) -> NDArray[np.bool_]:
    """Bool (H, W) mask of the pixels covered by the hands of one view.

    ``keypoints_px``: (n_hands, 21, 3) rows (x px, y px, confidence) or (n_hands, 21, 2);
    NaN or low-confidence keypoints are skipped. A hand whose wrist or middle knuckle is
    missing takes its width from the longest visible bone. ``hull=False``: the bones
    alone, without the convex hull (the hand's own pixels, not what it may hide). Pure.
    """
    h, w = shape
    out = np.zeros((h, w), np.uint8)
    kp = np.asarray(keypoints_px, dtype=np.float64)
    if kp.ndim == 2:
        kp = kp[None]
    for hand in kp:
        xy = hand[:, :2]
        ok = np.isfinite(xy).all(axis=1)
        if hand.shape[1] > 2:
            ok &= np.nan_to_num(hand[:, 2]) >= min_confidence
        if ok.sum() < 2:
            continue
        width = _bone_width_px(xy, ok, width_of_palm)
        pts = np.zeros(xy.shape, np.int32)
        pts[ok] = np.round(xy[ok]).astype(np.int32)
        if hull and ok.sum() >= 3:
            cv2.fillPoly(out, [cv2.convexHull(pts[ok])], 1)
        xy_px = [(int(x), int(y)) for x, y in pts.tolist()]  # once per hand, not per bone
        seen = ok.tolist()
        for i, j in HAND_SKELETON:
            if seen[i] and seen[j]:
                cv2.line(out, xy_px[i], xy_px[j], 1, thickness=width, lineType=cv2.LINE_8)
    return out.astype(bool)


def _bone_width_px(xy: FloatArray, ok: NDArray[np.bool_], width_of_palm: float) -> int:
    if ok[WRIST] and ok[MIDDLE_MCP]:
        palm = float(np.linalg.norm(xy[MIDDLE_MCP] - xy[WRIST]))
    else:  # the longest visible bone stands in for the palm (a finger bone is shorter)
        lengths = [float(np.linalg.norm(xy[i] - xy[j])) for i, j in HAND_SKELETON
                   if ok[i] and ok[j]]  # fmt: skip
        palm = max(lengths, default=0.0)
    return max(2, int(round(width_of_palm * palm)))
