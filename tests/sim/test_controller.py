"""The arm's Cartesian velocity step (sim.controller): limits and convergence."""

from __future__ import annotations

import numpy as np
import pytest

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


def test_upright_rotation_turns_a_tilted_axis_onto_the_vertical_by_its_tilt_alone() -> None:
    from sim.controller import upright_rotation

    rng = np.random.default_rng(3)
    for _ in range(20):
        tilt, heading = rng.uniform(0.0, 1.2), rng.uniform(-np.pi, np.pi)
        axis = np.array([np.sin(tilt) * np.cos(heading), np.sin(tilt) * np.sin(heading),
                         np.cos(tilt)])  # fmt: skip
        r = upright_rotation(axis)
        np.testing.assert_allclose(r @ axis, [0, 0, 1], atol=1e-12)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) > 0
        # the smallest such turn: by the tilt, about a horizontal axis
        assert np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)) == pytest.approx(tilt)
    np.testing.assert_array_equal(upright_rotation(np.array([0.0, 0.0, 2.0])), np.eye(3))


def test_turn_towards_steps_at_most_the_limit_and_arrives() -> None:
    from sim.controller import turn_towards, upright_rotation

    start = np.eye(3)
    goal = upright_rotation(np.array([0.3, -0.2, 0.9]))
    r, steps = start, 0
    while not np.allclose(r, goal, atol=1e-12):
        nxt = turn_towards(r, goal, 0.05)
        step = np.arccos(np.clip((np.trace(nxt @ r.T) - 1) / 2, -1, 1))
        assert step <= 0.05 + 1e-9
        np.testing.assert_allclose(nxt @ nxt.T, np.eye(3), atol=1e-9)
        r, steps = nxt, steps + 1
        assert steps < 100
    total = np.arccos(np.clip((np.trace(goal) - 1) / 2, -1, 1))
    assert steps == int(np.ceil(total / 0.05))
