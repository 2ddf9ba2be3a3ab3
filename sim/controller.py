"""The arm's Cartesian controller: one velocity step per video frame, and the tool turns that
put a held container upright for the delivery (pure functions).

A proportional pull towards the target, capped by the speed limit and by the speed
from which the arm can still stop within the remaining distance, then limited in
acceleration. The episode turns the new velocity into a TCP point one frame ahead and
asks the IK for it (``sim.episode``).

>>> import numpy as np
>>> from replay.schema import FRAME_RATE_HZ
>>> v = tcp_velocity(np.array([0.1, 0.0, 0.0]), np.zeros(3), np.zeros(3), gain=0.5,
...                  max_speed_m_s=0.5, max_accel_m_s2=2.0, dt_s=1 / FRAME_RATE_HZ)
>>> bool(0 < v[0] <= 2.0 / FRAME_RATE_HZ + 1e-12)    # the first step is acceleration-limited
True
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sim.portable_linalg import matmul, norm

FloatArray = NDArray[np.float64]

STOPPING_MARGIN = 0.7
"""Fraction of the braking distance the cap allows for (room to stop before the target)."""


def tcp_velocity(
    target_m: FloatArray, tcp_m: FloatArray, velocity_m_s: FloatArray, *, gain: float,
    max_speed_m_s: float, max_accel_m_s2: float, dt_s: float,
) -> FloatArray:  # fmt: skip
    """The TCP's next velocity (m/s, world) towards ``target_m`` from ``tcp_m`` given its
    current ``velocity_m_s``: proportional (``gain`` per frame of ``dt_s`` s), never faster
    than ``max_speed_m_s`` nor than what can stop within the distance, and changed by at most
    ``max_accel_m_s2 * dt_s`` per step."""
    dist = float(np.linalg.norm(target_m - tcp_m))
    want = gain * (target_m - tcp_m) / dt_s
    n = float(np.linalg.norm(want))
    cap = min(max_speed_m_s, math.sqrt(2 * max_accel_m_s2 * STOPPING_MARGIN * dist))
    if n > cap:
        want *= cap / n
    dv = want - velocity_m_s
    n = float(np.linalg.norm(dv))
    if n > max_accel_m_s2 * dt_s:
        dv *= max_accel_m_s2 * dt_s / n
    return np.asarray(velocity_m_s + dv, dtype=np.float64)


def _axis_angle_matrix(axis: FloatArray, angle_rad: float) -> FloatArray:
    """Rotation matrix (3×3) of ``angle_rad`` about the unit vector ``axis`` (Rodrigues)."""
    x, y, z = (float(v) for v in axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle_rad) * k + (1.0 - math.cos(angle_rad)) * matmul(k, k)


def upright_rotation(axis: FloatArray, keep_rad: float = 0.0) -> FloatArray:
    """The smallest rotation (3×3, world) turning the direction ``axis`` (a container's own
    z axis in the world) towards the vertical +z until at most ``keep_rad`` (rad) of its
    tilt is left: what puts a tilted container (back) within reach of standing upright.

    >>> a = np.array([0.0, math.sin(0.2), math.cos(0.2)])
    >>> np.round(matmul(upright_rotation(a), a), 12).tolist()
    [0.0, 0.0, 1.0]
    >>> round(math.acos(float(matmul(upright_rotation(a, keep_rad=0.05), a)[2])), 12)
    0.05
    """
    a = np.asarray(axis, dtype=np.float64) / max(norm(np.asarray(axis, np.float64)), 1e-12)
    v = np.array([a[1], -a[0], 0.0])  # a × z
    s = norm(v)
    angle = math.atan2(s, float(a[2])) - max(keep_rad, 0.0)
    if angle <= 0.0:
        return np.eye(3)
    if s < 1e-12:  # upside down: any horizontal axis
        return _axis_angle_matrix(np.array([1.0, 0.0, 0.0]), angle)
    return _axis_angle_matrix(v / s, angle)


def turn_towards(r_from: FloatArray, r_to: FloatArray, max_angle_rad: float) -> FloatArray:
    """The orientation (3×3) one step from ``r_from`` towards ``r_to``: ``r_to`` when within
    ``max_angle_rad`` (rad), else turned by that much about the axis between them."""
    e = matmul(r_to, r_from.T)
    angle = math.acos(max(-1.0, min(1.0, (float(e[0, 0] + e[1, 1] + e[2, 2]) - 1.0) / 2.0)))
    if angle <= max_angle_rad:
        return np.array(r_to, dtype=np.float64)
    axis = np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])
    n = norm(axis)
    if n < 1e-12:  # half a turn apart: no preferred way (never the case for a tilt)
        return np.array(r_to, dtype=np.float64)
    return matmul(_axis_angle_matrix(axis / n, max_angle_rad), r_from)
