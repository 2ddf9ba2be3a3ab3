"""Synthetic hand poses and the kinematic PyBullet hand built from them."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from replay.schema import HAND_SKELETON
from sim.hand_body import HandBody, bone_poses
from sim.hand_pose import grip_pose, hand_direction, open_pose


@pytest.mark.parametrize("side", ["left", "right"])
def test_grip_pose_wraps_the_object_at_the_grip_height(side: str) -> None:
    kp = grip_pose(side, (0.1, 0.2), 0.04, 0.7, approach=(0.0, 1.0), spread=1.0)
    radial = np.linalg.norm(kp[:, :2] - [0.1, 0.2], axis=1)
    assert kp.shape == (21, 3)
    assert radial.min() > 0.04  # nothing inside the object
    fingers = kp[5:]
    assert np.abs(np.linalg.norm(fingers[:, :2] - [0.1, 0.2], axis=1) - 0.049).max() < 1e-9
    assert kp[:, 2].min() > 0.66 and kp[:, 2].max() < 0.74
    # index above little finger; the wider spread covers more height
    assert kp[8, 2] > kp[20, 2]
    wide = grip_pose(side, (0.1, 0.2), 0.04, 0.7, spread=1.5)
    assert np.ptp(wide[:, 2]) > np.ptp(kp[:, 2])


def test_left_and_right_are_mirror_images() -> None:
    left = grip_pose("left", (0.0, 0.0), 0.04, 0.7, approach=(0.0, 1.0))
    right = grip_pose("right", (0.0, 0.0), 0.04, 0.7, approach=(0.0, 1.0))
    np.testing.assert_allclose(left * [-1, 1, 1], right, atol=1e-12)


def test_open_pose_is_flat_and_points_along_direction() -> None:
    kp = open_pose("right", (0.0, 0.0, 0.8), direction=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(kp[:, 2], 0.8, atol=1e-12)
    np.testing.assert_allclose(hand_direction(kp), [0.0, 1.0, 0.0], atol=0.1)


def test_hand_body_follows_new_keypoints_and_holds_nan_parts() -> None:
    cid = p.connect(p.DIRECT)
    try:
        kp = grip_pose("right", (0.0, 0.0), 0.04, 0.7)
        hand = HandBody.build(cid, kp)
        assert len(hand.bone_ids) == len(HAND_SKELETON)
        moved = kp + [0.0, 0.0, 0.1]
        moved[8] = np.nan  # index tip lost: its bone keeps the previous pose
        hand.pose(moved)
        mid, _, _ = bone_poses(moved)
        for i, body in enumerate(hand.bone_ids):
            pos = np.array(p.getBasePositionAndOrientation(body, physicsClientId=cid)[0])
            if np.all(np.isfinite(mid[i])):
                np.testing.assert_allclose(pos, mid[i], atol=1e-6)
            else:
                np.testing.assert_allclose(pos, bone_poses(kp)[0][i], atol=1e-6)
        # a sphere dropped in the fist's way collides with the kinematic hand
        cyl = p.createCollisionShape(p.GEOM_CYLINDER, radius=0.04, height=0.2, physicsClientId=cid)
        body = p.createMultiBody(0, cyl, -1, [0.0, 0.0, 0.8], physicsClientId=cid)
        gaps = [
            min(c[8] for c in p.getClosestPoints(b, body, 0.05, physicsClientId=cid))
            for b in hand.bone_ids[-4:]
        ]
        assert max(gaps) < 0.01
    finally:
        p.disconnect(cid)


def test_palm_poses_of_a_track_are_each_frames_palm_pose() -> None:
    """The whole-track palm boxes (one pass, as the episode poses the hands) are, frame by
    frame and to the last bit, those of :func:`sim.hand_body.palm_pose`; a frame with a
    missing palm keypoint is NaN in both."""
    from sim.hand_body import palm_pose, palm_poses
    from sim.hand_pose import grip_pose

    rng = np.random.default_rng(3)
    base = grip_pose("right", (0.1, -0.2), 0.04, 0.9)
    track = base[None] + rng.normal(0.0, 0.01, (40, 21, 3))
    track[7, 5] = np.nan  # the index knuckle: a palm keypoint
    track[8, 8] = np.nan  # a fingertip: not one
    centre, quat, half = palm_poses(track)
    for t in range(len(track)):
        one = palm_pose(track[t])
        for a, b in zip(one, (centre[t], quat[t], half[t]), strict=True):
            assert a.tobytes() == b.tobytes(), t
    assert np.isnan(centre[7]).all() and np.isfinite(centre[8]).all()


def test_same_values_is_array_equal_with_equal_nan() -> None:
    """The re-pose check (``sim.hand_body.same_values``) answers as
    ``np.array_equal(a, b, equal_nan=True)``: NaN where both have it, -0.0 as 0.0."""
    from sim.hand_body import same_values

    rng = np.random.default_rng(5)
    base = rng.normal(size=(21, 3))
    base[3] = np.nan
    cases = [base.copy(), base + 1e-12, np.where(base == base, base, 0.0), -0.0 * base,
             np.zeros((21, 3)), -np.zeros((21, 3)), base[:20]]  # fmt: skip
    for a in cases:
        for b in cases:
            want = a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))
            assert same_values(a, b) == want
