"""The hands' occlusion mask drawn from 2D keypoints."""

from __future__ import annotations

import numpy as np

from perception.occlusion import hand_occlusion_mask
from replay.schema import HAND_SKELETON


def _hand(origin: tuple[float, float], scale: float) -> np.ndarray:
    """21 keypoints (x, y, conf) of an open hand: wrist, then 5 fingers of 4 joints."""
    kp = np.zeros((21, 3))
    kp[0, :2] = origin
    for finger in range(5):
        angle = np.deg2rad(-60 + 30 * finger)
        for j in range(4):
            d = scale * (0.4 + 0.25 * j) if finger else scale * (0.25 + 0.2 * j)
            kp[1 + 4 * finger + j, :2] = (origin[0] + d * np.sin(angle),
                                          origin[1] - d * np.cos(angle))
    kp[:, 2] = 0.9
    return kp


def test_mask_covers_bones_and_palm_and_scales_with_the_hand() -> None:
    small = hand_occlusion_mask(_hand((100, 150), 40)[None], (300, 400))
    big = hand_occlusion_mask(_hand((100, 150), 80)[None], (300, 400))
    assert small.sum() > 0 and big.sum() > 3 * small.sum()  # area ~ scale²
    kp = _hand((100, 150), 40)
    for i, j in HAND_SKELETON:  # every bone's midpoint is covered
        x, y = np.round((kp[i, :2] + kp[j, :2]) / 2).astype(int)
        assert small[y, x]
    assert not small[10, 390] and not small[290, 10]


def test_missing_and_unconfident_keypoints_are_skipped() -> None:
    kp = _hand((200, 150), 40)
    kp[5:, :2] = np.nan  # only the thumb and wrist
    part = hand_occlusion_mask(kp[None], (300, 400))
    full = hand_occlusion_mask(_hand((200, 150), 40)[None], (300, 400))
    assert 0 < part.sum() < full.sum() and not (part & ~full).any()
    low = _hand((200, 150), 40)
    low[:, 2] = 0.05
    assert not hand_occlusion_mask(low[None], (300, 400)).any()
    assert not hand_occlusion_mask(np.full((2, 21, 3), np.nan), (300, 400)).any()
