"""Palm anchors and decoding, weighted NMS, hand regions, crops and landmark projection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception import hand_geometry as hg
from replay.schema import HAND_KEYPOINT_NAMES


def test_anchors_layout() -> None:
    a = hg.ssd_anchors()
    assert a.shape == (24 * 24 * 2 + 12 * 12 * 6, 2)
    np.testing.assert_allclose(a[0], [0.5 / 24, 0.5 / 24])
    np.testing.assert_allclose(a[1], a[0])  # two anchors per cell on the stride-8 grid
    np.testing.assert_allclose(a[2], [1.5 / 24, 0.5 / 24])  # x runs fastest
    np.testing.assert_allclose(a[2 * 24], [0.5 / 24, 1.5 / 24])
    np.testing.assert_allclose(a[1152:1158], np.tile([0.5 / 12, 0.5 / 12], (6, 1)))
    np.testing.assert_allclose(a[-1], [11.5 / 12, 11.5 / 12])


def test_decode_palms_box_and_keypoints() -> None:
    anchors = hg.ssd_anchors()
    raw = np.zeros((len(anchors), 18))
    logits = np.full(len(anchors), -10.0)
    k = 700
    raw[k, :4] = [9.6, -19.2, 38.4, 19.2]  # dx, dy, w, h in input px
    raw[k, 4:] = np.arange(14)
    logits[k] = 2.0
    s, boxes, kp = hg.decode_palms(raw, logits, anchors)
    assert s.shape == (1,) and s[0] == pytest.approx(1 / (1 + math.exp(-2)))
    cx, cy = anchors[k] + [0.05, -0.1]
    np.testing.assert_allclose(boxes[0], [cx - 0.1, cy - 0.05, cx + 0.1, cy + 0.05])
    np.testing.assert_allclose(kp[0], anchors[k] + np.arange(14).reshape(7, 2) / 192)


def test_weighted_nms_merges_overlaps_keeps_others() -> None:
    boxes = np.array([[0.1, 0.1, 0.3, 0.3], [0.12, 0.1, 0.32, 0.3], [0.6, 0.6, 0.8, 0.8]])
    scores = np.array([0.9, 0.6, 0.7])
    kps = np.stack([np.full((7, 2), v) for v in (0.2, 0.3, 0.7)])
    out = hg.weighted_nms(scores, boxes, kps, 0.3)
    assert [d.score for d in out] == [0.9, 0.7]
    w = np.array([0.9, 0.6]) / 1.5
    np.testing.assert_allclose(out[0].box, w @ boxes[:2])
    np.testing.assert_allclose(out[0].keypoints, np.full((7, 2), 0.2 * w[0] + 0.3 * w[1]))
    np.testing.assert_allclose(out[1].box, boxes[2])


def test_letterbox_round_trip() -> None:
    lb = hg.Letterbox.fit(1280, 720)
    assert lb.scale == pytest.approx(0.15) and lb.pad_x_px == 0 and lb.pad_y_px == 42
    pts = np.array([[0.0, 0.0], [1280.0, 720.0], [333.0, 444.0]])
    inp = pts @ lb.affine()[:, :2].T + lb.affine()[:, 2]
    np.testing.assert_allclose(lb.to_image(inp / 192), pts)


def test_hand_rotation_points_hand_up() -> None:
    wrist = np.array([100.0, 100.0])
    assert hg.hand_rotation(wrist, wrist + [0, -10]) == pytest.approx(0.0)  # fingers up
    assert hg.hand_rotation(wrist, wrist + [10, 0]) == pytest.approx(math.pi / 2)  # right
    assert abs(hg.hand_rotation(wrist, wrist + [0, 10])) == pytest.approx(math.pi)  # down


def test_roi_from_palm_shifts_towards_fingers() -> None:
    box = np.array([90.0, 90.0, 110.0, 110.0])  # 20 px palm centred at (100, 100)
    kp = np.zeros((7, 2))
    kp[0], kp[2] = [100, 110], [100, 90]  # wrist below, middle finger base above
    roi = hg.roi_from_palm(box, kp)
    assert roi.rotation_rad == pytest.approx(0.0)
    assert (roi.cx_px, roi.cy_px) == pytest.approx((100.0, 90.0))  # half a box up
    assert roi.size_px == pytest.approx(52.0)
    kp[0], kp[2] = [90, 100], [110, 100]  # pointing right
    roi = hg.roi_from_palm(box, kp)
    assert (roi.cx_px, roi.cy_px) == pytest.approx((110.0, 100.0))


@pytest.mark.parametrize("angle", [0.0, 0.7, -2.0, math.pi / 2])
def test_crop_and_landmark_projection_are_inverse(angle: float) -> None:
    import cv2

    roi = hg.HandRoi(400.0, 300.0, 150.0, angle)
    m = hg.crop_affine(roi, 224)
    crop_pts = np.array([[0.0, 0.0, 0.0], [224.0, 0.0, 1.0], [112.0, 112.0, 2.0],
                         [50.0, 170.0, -3.0]])  # fmt: skip
    img_pts = hg.landmarks_to_image(crop_pts, roi, 224)
    back = img_pts[:, :2] @ m[:, :2].T + m[:, 2]
    np.testing.assert_allclose(back, crop_pts[:, :2], atol=1e-6)
    np.testing.assert_allclose(img_pts[2, :2], [400.0, 300.0])
    np.testing.assert_allclose(img_pts[:, 2], crop_pts[:, 2] * 150 / 224)
    # the crop really samples there: a dot drawn in the image lands at its crop position
    img = np.zeros((600, 800, 3), np.uint8)
    x, y = np.round(img_pts[3, :2]).astype(int)
    cv2.circle(img, (int(x), int(y)), 4, (255, 255, 255), -1)
    crop = cv2.warpAffine(img, m, (224, 224))
    ys, xs = np.nonzero(crop[..., 0] > 128)
    assert abs(xs.mean() - 50) < 3 and abs(ys.mean() - 170) < 3


def _hand_px(angle: float, centre: tuple[float, float] = (300.0, 200.0)) -> np.ndarray:
    """A flat hand (21, 2) px pointing up (fingers at −y), rotated by ``angle``."""
    kp = np.zeros((21, 2))
    for f in range(5):
        for j in range(4):
            kp[1 + 4 * f + j] = [12.0 * (f - 2), -25.0 - 12.0 * j]
    c, s = math.cos(angle), math.sin(angle)
    return kp @ np.array([[c, -s], [s, c]]).T + centre


@pytest.mark.parametrize("angle", [0.0, 0.5, -1.2, 2.8])
def test_roi_from_landmarks_follows_the_hand(angle: float) -> None:
    kp = _hand_px(angle)
    roi = hg.roi_from_landmarks(kp)
    assert hg.normalize_angle(roi.rotation_rad - angle) == pytest.approx(0.0, abs=1e-9)
    # every landmark is inside the enlarged square
    local = (kp - [roi.cx_px, roi.cy_px]) @ np.array(
        [[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    assert (np.abs(local) < roi.size_px / 2).all()
    assert roi.size_px == pytest.approx(2 * 49)  # wrist .. thumb IP (49 px) long side, ×2


def test_mediapipe_order_is_openpose_order() -> None:
    def norm(n: str) -> str:
        return n.replace("_finger", "").replace("pinky", "little")

    mapped = [norm(hg.MEDIAPIPE_LANDMARK_NAMES[i]) for i in hg.MEDIAPIPE_TO_OPENPOSE]
    assert tuple(mapped) == HAND_KEYPOINT_NAMES
