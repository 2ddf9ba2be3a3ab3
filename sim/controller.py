"""The arm's Cartesian controller: one velocity step per video frame (a pure function).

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
