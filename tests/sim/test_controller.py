"""The arm's Cartesian velocity step (sim.controller): limits and convergence."""

from __future__ import annotations

import numpy as np

from replay.schema import FRAME_RATE_HZ
from sim.controller import tcp_velocity

LIMITS = {"gain": 0.5, "max_speed_m_s": 0.5, "max_accel_m_s2": 2.0,
          "dt_s": 1 / FRAME_RATE_HZ}


def test_steps_respect_the_acceleration_and_speed_limits_and_reach_the_target() -> None:
    target, tcp, v = np.array([0.6, -0.2, 0.1]), np.zeros(3), np.zeros(3)
    speeds = []
    for _ in range(300):
        v_next = tcp_velocity(target, tcp, v, **LIMITS)
        assert np.linalg.norm(v_next - v) <= 2.0 / 30 + 1e-12  # acceleration-limited
        v = v_next
        speeds.append(float(np.linalg.norm(v)))
        tcp = tcp + v / 30
    assert max(speeds) <= 0.5 + 1e-12  # speed-limited
    assert np.linalg.norm(target - tcp) < 1e-3  # and it gets there


def test_at_the_target_and_at_rest_it_stays() -> None:
    p = np.array([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(tcp_velocity(p, p, np.zeros(3), **LIMITS), np.zeros(3))
