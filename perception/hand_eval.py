"""Scoring 2D hand detections against hand-made labels (boxes, a few keypoints).

Labels are the JSON of ``benchmarks/labels/real_hands.json``: per image a list of
``{"side", "box": [x0, y0, x1, y1], "visibility", "keypoints": {name: [x, y]}}`` (px).
A detection is matched to a label when its landmark box overlaps the label's box by IoU
≥ ``min_iou`` or its palm centre lies inside the label box (greedy, best IoU first).

>>> lab = [HandLabel("left", np.array([0.0, 0, 10, 10]), "clear", {})]
>>> det = [np.tile([5.0, 5.0], (21, 1))]
>>> match_hands(lab, det)
[0]
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from perception.hand_geometry import box_iou, landmark_box
from replay.errors import InputError
from replay.schema import HAND_KEYPOINT_NAMES

FloatArray = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class HandLabel:
    """One labelled hand in one image (px)."""

    side: str  # the person's "left" or "right"
    box: FloatArray  # (4,) x_min, y_min, x_max, y_max
    visibility: str  # clear | occluded | blurred
    keypoints: dict[str, tuple[float, float]]


def load_labels(path: Path) -> dict[str, list[HandLabel]]:
    """Image file name → its labelled hands."""
    try:
        doc = json.loads(Path(path).read_text())
        out: dict[str, list[HandLabel]] = {}
        for name, hands in doc["images"].items():
            out[name] = []
            for h in hands:
                kps = {k: (float(v[0]), float(v[1])) for k, v in h.get("keypoints", {}).items()}
                bad = set(kps) - set(HAND_KEYPOINT_NAMES)
                if bad:
                    raise InputError(f"{path}: {name}: unknown keypoint names {sorted(bad)}")
                out[name].append(HandLabel(h["side"], np.asarray(h["box"], np.float64),
                                           h.get("visibility", "clear"), kps))  # fmt: skip
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: not a hand label file ({exc})") from None
    return out


def match_hands(
    labels: list[HandLabel], detections: list[FloatArray], min_iou: float = 0.25
) -> list[int]:
    """For each label, the index of its matched detection (keypoints (21, ≥2) px) or −1."""
    cands = []
    for i, lab in enumerate(labels):
        for j, kp in enumerate(detections):
            iou = float(box_iou(lab.box, landmark_box(kp))[0])
            palm = np.asarray(kp)[[0, 5, 9, 13, 17], :2].mean(axis=0)
            b = lab.box
            inside = b[0] <= palm[0] <= b[2] and b[1] <= palm[1] <= b[3]
            if iou >= min_iou or inside:
                cands.append((iou, i, j))
    out = [-1] * len(labels)
    used: set[int] = set()
    for _, i, j in sorted(cands, reverse=True):
        if out[i] < 0 and j not in used:
            out[i] = j
            used.add(j)
    return out


def keypoint_errors_px(label: HandLabel, keypoints: FloatArray) -> dict[str, float]:
    """Pixel distance of each labelled keypoint to the detection's (21, ≥2) px."""
    kp = np.asarray(keypoints)
    return {name: float(np.hypot(*(kp[HAND_KEYPOINT_NAMES.index(name), :2] - xy)))
            for name, xy in label.keypoints.items()}  # fmt: skip
