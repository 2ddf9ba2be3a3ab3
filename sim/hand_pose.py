"""Synthetic 21-keypoint hand poses (OpenPose layout, ``schema.HAND_KEYPOINT_NAMES``).

Pure functions, metres, world frame (z up). Two poses:

* :func:`grip_pose` — a hand holding a vertical cylinder-like object of a
  given radius from the side (cylindrical power grasp): the palm is tangent
  to the object, the knuckle line is vertical (index on top, little at the
  bottom), the four fingers wrap around the object in the direction away
  from the wrist and the thumb wraps the other way near the top.
* :func:`open_pose` — a flat, open hand.

>>> import numpy as np
>>> kp = grip_pose("right", axis_xy_m=(0.0, 0.0), radius_m=0.04, grip_z_m=0.7,
...                approach=(0.0, 1.0))
>>> kp.shape
(21, 3)
>>> bool(np.all(np.linalg.norm(kp[1:, :2], axis=1) > 0.04))  # nothing inside the object
True
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from replay.schema import N_HAND_KEYPOINTS

FloatArray = NDArray[np.float64]

# Phalanx lengths (proximal, middle, distal) of an adult hand, m; thumb: (metacarpal, proximal,
# distal) from the CMC.
FINGER_LENGTHS_M: tuple[tuple[float, float, float], ...] = (
    (0.040, 0.024, 0.020),  # index
    (0.044, 0.028, 0.022),  # middle
    (0.040, 0.026, 0.021),  # ring
    (0.032, 0.020, 0.018),  # little
)
THUMB_LENGTHS_M: tuple[float, float, float] = (0.036, 0.031, 0.026)
KNUCKLE_SPACING_M = 0.018
"""Vertical distance between neighbouring finger knuckles at spread 1."""
FINGER_THICKNESS_M = 0.009
"""Radius of a finger (keypoints sit this far from the object surface)."""
PALM_LENGTH_M = 0.085
"""Wrist to middle-finger knuckle."""


def _unit(v: FloatArray) -> FloatArray:
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ValueError("zero-length direction")
    return v / n


def grip_pose(
    side: str,
    axis_xy_m: tuple[float, float] | FloatArray,
    radius_m: float,
    grip_z_m: float,
    approach: tuple[float, float] | FloatArray = (0.0, 1.0),
    spread: float = 1.0,
    wrap: float = 1.0,
    scale: float = 1.0,
) -> FloatArray:
    """Keypoints (21, 3) m of a ``side`` ("left"/"right") hand gripping a vertical object.

    ``axis_xy_m`` is the object's vertical axis (world x, y, m); ``radius_m``
    its radius at the grip height ``grip_z_m`` (the middle of the knuckle line,
    world z, m). ``approach`` is the horizontal direction from the hand towards
    the axis (the hand's "direction" vector). ``spread`` scales the vertical
    spacing of the fingers (1 = four fingers over ~5.4 cm; the whole hand
    covers about ``grip_z ± (0.027·spread + 0.02)``). ``wrap`` in (0, 1] scales
    how far the fingers curl around (1 = in contact along the surface).
    ``scale`` scales all lengths (hand size).
    """
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    axis = np.array([float(axis_xy_m[0]), float(axis_xy_m[1]), 0.0])
    d = _unit(np.array([float(approach[0]), float(approach[1]), 0.0]))
    up = np.array([0.0, 0.0, 1.0])
    # Fingers of a right hand (palm facing d, index on top) point to d x up.
    t: FloatArray = np.cross(d, up) * (1.0 if side == "right" else -1.0)
    ring_r = radius_m + FINGER_THICKNESS_M * scale  # keypoints sit on this circle

    def on_circle(angle: float, z: float, rr: float = ring_r) -> FloatArray:
        # angle 0 = the side of the object facing the hand (direction -d); positive towards t
        radial = -d * np.cos(angle) + t * np.sin(angle)
        point: FloatArray = axis + radial * rr + up * z
        return point

    kp = np.zeros((N_HAND_KEYPOINTS, 3))
    # Knuckles slightly past the contact point in the curl direction; the palm is tangent at 0.
    knuckle_angle = 0.35 * PALM_LENGTH_M * scale / max(ring_r, 1e-3)
    knuckle_angle = min(knuckle_angle, 0.9)
    spacing = KNUCKLE_SPACING_M * spread * scale
    z_offsets = np.array([1.5, 0.5, -0.5, -1.5]) * spacing
    for finger, lengths in enumerate(FINGER_LENGTHS_M):
        base = 5 + 4 * finger
        z = grip_z_m + z_offsets[finger]
        angle = knuckle_angle
        kp[base] = on_circle(angle, z)
        for j, length in enumerate(lengths):
            angle += wrap * length * scale / ring_r
            angle = min(angle, 1.9 * np.pi - 0.2 * j)  # never through the thumb side
            kp[base + 1 + j] = on_circle(angle, z)
    # Wrist: behind the contact point, on the tangent line away from the fingers, a bit low.
    contact = axis - d * (radius_m + 0.5 * FINGER_THICKNESS_M * scale)
    wrist = contact - t * 0.6 * PALM_LENGTH_M * scale - d * 0.02 * scale
    wrist[2] = grip_z_m - 0.02 * scale
    kp[0] = wrist
    # Thumb: CMC near the wrist, then wraps the other way (negative angles) near the top.
    thumb_z = grip_z_m + z_offsets[0] + 0.004 * scale
    cmc = contact - t * 0.35 * PALM_LENGTH_M * scale - d * 0.015 * scale
    cmc[2] = grip_z_m + 0.3 * spacing
    kp[1] = cmc
    angle = -0.25 * PALM_LENGTH_M * scale / max(ring_r, 1e-3)
    for j, length in enumerate(THUMB_LENGTHS_M):
        angle -= wrap * length * scale / ring_r
        angle = max(angle, -1.6 * np.pi)
        z = cmc[2] + (thumb_z - cmc[2]) * (j + 1) / 3.0
        kp[2 + j] = on_circle(angle, z)
    return kp


def open_pose(
    side: str,
    wrist_m: tuple[float, float, float] | FloatArray,
    direction: tuple[float, float, float] | FloatArray = (0.0, 1.0, 0.0),
    palm_normal: tuple[float, float, float] | FloatArray = (0.0, 0.0, -1.0),
    spread: float = 1.0,
    scale: float = 1.0,
) -> FloatArray:
    """Keypoints (21, 3) m of a flat open hand.

    ``wrist_m`` world position; ``direction`` wrist → middle fingertip;
    ``palm_normal`` the way the palm faces (made orthogonal to ``direction``);
    ``spread`` scales the angle between the fingers.
    """
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    w = np.asarray(wrist_m, dtype=np.float64)
    f = _unit(np.asarray(direction, dtype=np.float64))
    n = np.asarray(palm_normal, dtype=np.float64)
    n = _unit(n - f * float(n @ f))
    # Thumb side: for a right hand with palm facing n and fingers along f, thumb is at f x n.
    thumb_side = np.cross(f, n) * (1.0 if side == "right" else -1.0)
    kp = np.zeros((N_HAND_KEYPOINTS, 3))
    kp[0] = w
    lateral = np.array([1.5, 0.5, -0.5, -1.5]) * KNUCKLE_SPACING_M * scale
    fan = np.array([0.12, 0.04, -0.04, -0.12]) * spread
    for finger, lengths in enumerate(FINGER_LENGTHS_M):
        base = 5 + 4 * finger
        knuckle = w + f * PALM_LENGTH_M * scale * (1.0 - 0.05 * abs(lateral[finger]) / 0.027)
        knuckle = knuckle + thumb_side * lateral[finger]
        kp[base] = knuckle
        direction_f = _unit(f * np.cos(fan[finger]) + thumb_side * np.sin(fan[finger]))
        point = knuckle
        for j, length in enumerate(lengths):
            point = point + direction_f * length * scale
            kp[base + 1 + j] = point
    thumb_dir = _unit(f * np.cos(0.7 * spread + 0.3) + thumb_side * np.sin(0.7 * spread + 0.3))
    point = w + thumb_side * 0.02 * scale + f * 0.02 * scale
    kp[1] = point
    for j, length in enumerate(THUMB_LENGTHS_M):
        point = point + thumb_dir * length * scale
        kp[2 + j] = point
    return kp


def hand_direction(keypoints_m: FloatArray) -> FloatArray:
    """Unit "direction" vector of a hand (wrist → mean of the finger knuckles), world."""
    kp = np.asarray(keypoints_m, dtype=np.float64)
    knuckles = kp[[5, 9, 13, 17]].mean(axis=0)
    return _unit(knuckles - kp[0])
