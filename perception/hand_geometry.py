"""Pure geometry of the MediaPipe-style hand detector: palm anchors and decoding, hand
regions of interest (rotated squares), crops and landmark projection, tracking regions.

Conventions: image pixel coordinates (x right, y down, continuous, pixel i covers
[i, i+1)); a :class:`HandRoi` is a square of side ``size_px`` centred at
(``cx_px``, ``cy_px``), rotated by ``rotation_rad`` (local → image:
``c + R(r) · (u, v)``, R the usual 2×2 rotation; r = 0 means the hand points up,
the fingers at −v).

The numbers (anchor layers, scales, crop enlargement and shifts) are MediaPipe Hands'
published graph options; the code is ours.

>>> a = ssd_anchors()
>>> a.shape
(2016, 2)
>>> MEDIAPIPE_TO_OPENPOSE.tolist() == list(range(21))
True
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

PALM_INPUT_PX = 192
LANDMARK_INPUT_PX = 224
N_PALM_KEYPOINTS = 7
PALM_WRIST, PALM_MIDDLE_MCP = 0, 2  # palm keypoints defining the hand's direction

MEDIAPIPE_LANDMARK_NAMES: tuple[str, ...] = (
    "wrist",
    "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_finger_mcp", "index_finger_pip", "index_finger_dip", "index_finger_tip",
    "middle_finger_mcp", "middle_finger_pip", "middle_finger_dip", "middle_finger_tip",
    "ring_finger_mcp", "ring_finger_pip", "ring_finger_dip", "ring_finger_tip",
    "pinky_mcp", "pinky_pip", "pinky_dip", "pinky_tip",
)  # fmt: skip
"""MediaPipe's 21 hand landmarks in model output order."""

MEDIAPIPE_TO_OPENPOSE = np.arange(21)
"""``openpose[k] = mediapipe[MEDIAPIPE_TO_OPENPOSE[k]]``: both layouts are wrist, then
thumb, index, middle, ring, little finger from base to tip (tested against
``replay.schema.HAND_KEYPOINT_NAMES``), so the map is the identity."""

ROI_LANDMARKS = np.array([0, 1, 2, 3, 5, 6, 9, 10, 13, 14, 17, 18])
"""Landmarks that bound the next frame's region (wrist, thumb base, finger bases):
the fingertips move too fast to bound it."""


@dataclasses.dataclass(frozen=True)
class AnchorConfig:
    """SSD anchor layout of the palm model (192×192 input, fixed-size anchors)."""

    input_px: int = PALM_INPUT_PX
    strides: tuple[int, ...] = (8, 16, 16, 16)
    anchors_per_layer: int = 2  # aspect ratio 1.0 + the interpolated scale
    offset: float = 0.5


def ssd_anchors(config: AnchorConfig | None = None) -> FloatArray:
    """Anchor centres (N, 2) normalised to the model input [0, 1], in the model's order:
    consecutive layers of one stride share a grid; per cell, all their anchors."""
    c = config or AnchorConfig()
    out: list[FloatArray] = []
    i = 0
    while i < len(c.strides):
        j = i
        while j < len(c.strides) and c.strides[j] == c.strides[i]:
            j += 1
        n = math.ceil(c.input_px / c.strides[i])
        per_cell = (j - i) * c.anchors_per_layer
        ys, xs = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        centres = np.stack([(xs.ravel() + c.offset) / n, (ys.ravel() + c.offset) / n], axis=1)
        out.append(np.repeat(centres, per_cell, axis=0))
        i = j
    return np.concatenate(out)


@dataclasses.dataclass(frozen=True)
class PalmDetection:
    """One palm in normalised model-input coordinates [0, 1]."""

    score: float
    box: FloatArray  # (4,) x_min, y_min, x_max, y_max
    keypoints: FloatArray  # (7, 2) x, y


def sigmoid(x: FloatArray, clip: float = 100.0) -> FloatArray:
    """Logistic function of clipped logits."""
    return np.asarray(1.0 / (1.0 + np.exp(-np.clip(x, -clip, clip))))


def decode_palms(
    raw_boxes: FloatArray,
    raw_scores: FloatArray,
    anchors: FloatArray,
    min_score: float = 0.5,
    input_px: int = PALM_INPUT_PX,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Decode the palm model's outputs: boxes (N, 18) (x, y, w, h, 7 × (x, y), input px
    relative to the anchor centre) and logits (N,) or (N, 1).

    Returns (scores (M,), boxes (M, 4) x_min, y_min, x_max, y_max, keypoints (M, 7, 2)),
    normalised to the input, of the anchors whose sigmoid score ≥ ``min_score``.
    """
    raw = np.asarray(raw_boxes, dtype=np.float64).reshape(len(anchors), -1)
    scores = sigmoid(np.asarray(raw_scores, dtype=np.float64).reshape(-1))
    keep = scores >= min_score
    raw, a, s = raw[keep], anchors[keep], scores[keep]
    cx = raw[:, 0] / input_px + a[:, 0]
    cy = raw[:, 1] / input_px + a[:, 1]
    w, h = raw[:, 2] / input_px, raw[:, 3] / input_px
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    kp = raw[:, 4 : 4 + 2 * N_PALM_KEYPOINTS].reshape(-1, N_PALM_KEYPOINTS, 2) / input_px
    kp = kp + a[:, None, :]
    return s, boxes, kp


def box_iou(a: FloatArray, b: FloatArray) -> FloatArray:
    """IoU of one box (4,) with boxes (N, 4) (x_min, y_min, x_max, y_max)."""
    bb = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    ix = np.clip(np.minimum(a[2], bb[:, 2]) - np.maximum(a[0], bb[:, 0]), 0, None)
    iy = np.clip(np.minimum(a[3], bb[:, 3]) - np.maximum(a[1], bb[:, 1]), 0, None)
    inter = ix * iy
    area = (a[2] - a[0]) * (a[3] - a[1]) + (bb[:, 2] - bb[:, 0]) * (bb[:, 3] - bb[:, 1]) - inter
    return np.asarray(np.where(area > 0, inter / np.maximum(area, 1e-12), 0.0))


def weighted_nms(
    scores: FloatArray, boxes: FloatArray, keypoints: FloatArray, iou_threshold: float = 0.3
) -> list[PalmDetection]:
    """Weighted non-maximum suppression: the best remaining detection and every other one
    overlapping it by IoU > ``iou_threshold`` are merged into their score-weighted mean
    box and keypoints (keeping the best score); best first."""
    order = np.argsort(-np.asarray(scores), kind="stable")
    remaining = list(order)
    out: list[PalmDetection] = []
    while remaining:
        idx = np.array(remaining)
        ious = box_iou(boxes[idx[0]], boxes[idx])
        group = idx[ious > iou_threshold]
        if group.size == 0:
            group = idx[:1]
        w = scores[group] / scores[group].sum()
        out.append(PalmDetection(
            float(scores[idx[0]]),
            (boxes[group] * w[:, None]).sum(axis=0),
            (keypoints[group] * w[:, None, None]).sum(axis=0),
        ))  # fmt: skip
        gset = set(group.tolist())
        remaining = [i for i in remaining if i not in gset]
    return out


@dataclasses.dataclass(frozen=True)
class Letterbox:
    """Image → square model input: ``input = image · scale + (pad_x, pad_y)`` in px."""

    scale: float
    pad_x_px: float
    pad_y_px: float
    input_px: int

    @staticmethod
    def fit(width_px: int, height_px: int, input_px: int = PALM_INPUT_PX) -> Letterbox:
        """The aspect-preserving fit of a width × height image, centred, zero borders."""
        s = input_px / max(width_px, height_px)
        return Letterbox(s, (input_px - width_px * s) / 2, (input_px - height_px * s) / 2,
                         input_px)  # fmt: skip

    def to_image(self, xy_norm: FloatArray) -> FloatArray:
        """Normalised input coordinates (..., 2) → image px."""
        p = np.asarray(xy_norm, dtype=np.float64) * self.input_px
        return np.asarray((p - [self.pad_x_px, self.pad_y_px]) / self.scale)

    def affine(self) -> FloatArray:
        """2×3 matrix image px → input px (for ``cv2.warpAffine``)."""
        return np.array([[self.scale, 0, self.pad_x_px], [0, self.scale, self.pad_y_px]])


@dataclasses.dataclass(frozen=True)
class HandRoi:
    """A rotated square region of the image holding one hand (px, rad)."""

    cx_px: float
    cy_px: float
    size_px: float
    rotation_rad: float

    def corners(self) -> FloatArray:
        """Image px (3, 2) of the crop's top-left, top-right and bottom-left corners."""
        h = self.size_px / 2
        local = np.array([[-h, -h], [h, -h], [-h, h]])
        return local_to_image(local, self)

    def box(self) -> FloatArray:
        """Axis-aligned bounding box (4,) x_min, y_min, x_max, y_max px of the square."""
        h = self.size_px / 2
        pts = local_to_image(np.array([[-h, -h], [h, -h], [-h, h], [h, h]]), self)
        return np.concatenate([pts.min(axis=0), pts.max(axis=0)])


def _rot(r: float) -> FloatArray:
    c, s = math.cos(r), math.sin(r)
    return np.array([[c, -s], [s, c]])


def local_to_image(uv: FloatArray, roi: HandRoi) -> FloatArray:
    """ROI-local px offsets (..., 2) from its centre → image px."""
    return np.asarray(np.asarray(uv) @ _rot(roi.rotation_rad).T + [roi.cx_px, roi.cy_px])


def normalize_angle(r: float) -> float:
    """An angle wrapped to [−π, π)."""
    return (r + math.pi) % (2 * math.pi) - math.pi


def hand_rotation(p0: FloatArray, p1: FloatArray) -> float:
    """Rotation (rad) that makes the direction p0 → p1 (image px) point up."""
    return normalize_angle(math.pi / 2 - math.atan2(-(p1[1] - p0[1]), p1[0] - p0[0]))


def transform_roi(
    cx: float, cy: float, w: float, h: float, r: float, scale: float, shift_y: float
) -> HandRoi:
    """Shift a rotated w × h rectangle by ``shift_y`` of its height along its own y axis,
    make it square on its long side and enlarge by ``scale``."""
    dx, dy = _rot(r) @ np.array([0.0, shift_y * h])
    return HandRoi(cx + float(dx), cy + float(dy), max(w, h) * scale, r)


PALM_ROI_SCALE, PALM_ROI_SHIFT_Y = 2.6, -0.5
TRACK_ROI_SCALE, TRACK_ROI_SHIFT_Y = 2.0, -0.1


def roi_from_palm(box_px: FloatArray, keypoints_px: FloatArray) -> HandRoi:
    """The hand region from a palm box (4,) and its 7 keypoints (7, 2), image px: rotated
    so the wrist → middle-finger-base direction points up, shifted towards the fingers,
    enlarged 2.6× so the whole hand fits."""
    r = hand_rotation(keypoints_px[PALM_WRIST], keypoints_px[PALM_MIDDLE_MCP])
    cx, cy = (box_px[0] + box_px[2]) / 2, (box_px[1] + box_px[3]) / 2
    w, h = box_px[2] - box_px[0], box_px[3] - box_px[1]
    return transform_roi(float(cx), float(cy), float(w), float(h), r, PALM_ROI_SCALE,
                         PALM_ROI_SHIFT_Y)  # fmt: skip


def roi_from_landmarks(landmarks_px: FloatArray) -> HandRoi:
    """The next frame's hand region from this frame's landmarks (21, ≥2) image px: rotated
    by the wrist → finger-base direction, bounding the wrist and finger bases in that
    rotated frame, enlarged 2× and shifted slightly towards the fingers."""
    lm = np.asarray(landmarks_px, dtype=np.float64)[:, :2]
    p0 = lm[0]
    p1 = ((lm[5] + lm[13]) / 2 + lm[9]) / 2
    r = hand_rotation(p0, p1)
    pts = lm[ROI_LANDMARKS]
    c0 = (pts.min(axis=0) + pts.max(axis=0)) / 2
    local = (pts - c0) @ _rot(r)  # image → rotated frame (R^T applied on the right)
    lo, hi = local.min(axis=0), local.max(axis=0)
    centre = c0 + _rot(r) @ ((lo + hi) / 2)
    w, h = hi - lo
    return transform_roi(float(centre[0]), float(centre[1]), float(w), float(h), r,
                         TRACK_ROI_SCALE, TRACK_ROI_SHIFT_Y)  # fmt: skip


def crop_affine(roi: HandRoi, out_px: int = LANDMARK_INPUT_PX) -> FloatArray:
    """2×3 matrix image px → crop px mapping the ROI square onto an out × out crop
    (the inverse of :func:`landmarks_to_image`)."""
    k = out_px / roi.size_px
    rt = _rot(roi.rotation_rad).T * k
    t = out_px / 2 - rt @ np.array([roi.cx_px, roi.cy_px])
    affine: NDArray[np.float64] = np.c_[rt, t]
    return affine


def landmarks_to_image(
    landmarks_crop: FloatArray, roi: HandRoi, crop_px: int = LANDMARK_INPUT_PX
) -> FloatArray:
    """Landmarks (21, 3) in crop px (x, y, relative depth z) → image px (21, 3): x, y in
    the image, z scaled like x and y (px, relative to the wrist's depth)."""
    lm = np.asarray(landmarks_crop, dtype=np.float64).reshape(-1, 3)
    k = roi.size_px / crop_px
    uv = (lm[:, :2] - crop_px / 2) * k
    out = np.empty_like(lm)
    out[:, :2] = local_to_image(uv, roi)
    out[:, 2] = lm[:, 2] * k
    return out


def landmark_box(landmarks_px: FloatArray) -> FloatArray:
    """Axis-aligned box (4,) of landmarks (21, ≥2) px."""
    lm = np.asarray(landmarks_px)[:, :2]
    return np.concatenate([lm.min(axis=0), lm.max(axis=0)])
