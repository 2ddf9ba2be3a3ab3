"""The scoring functions reproduce DESIGN §4's equations on hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from replay import scoring
from replay.scoring import (
    ScoreParameters,
    delivery_accuracy,
    effort_from_force,
    force_from_effort,
    grasp_force_n,
    human_safety,
    mass_bias,
    object_safety,
)


def test_defaults_are_the_papers() -> None:
    p = ScoreParameters()
    assert p.margin_m == pytest.approx(0.021) and p.c == 0.995
    assert (p.eta_m, p.phi_rad) == (0.5, math.pi / 4)
    assert (p.a_max, p.mu, p.g, p.human_distance) == (27.9, 1.0, 9.81, "min")
    with pytest.raises(AttributeError):
        p.c = 0.9  # type: ignore[misc]


def test_human_safety() -> None:
    assert human_safety(0.0) == pytest.approx(0.005, abs=1e-15)
    assert human_safety(0.021) == pytest.approx(0.995, abs=1e-15)
    assert human_safety(0.0105) == pytest.approx(0.5, abs=1e-15)  # l = L/2
    assert human_safety(-0.01) == human_safety(0.0)  # clamped at 0
    # by hand: l = 2L -> 1 / (1 + exp(ln(1/199)*3)) = 199^3 / (1 + 199^3)
    assert human_safety(0.042) == pytest.approx(199**3 / (1 + 199**3), rel=1e-14)
    assert float(human_safety(10.0)) == pytest.approx(1.0)
    assert human_safety(0.01, margin_m=0.02, c=0.9) == pytest.approx(0.5)
    assert human_safety(0.0, c=0.9) == pytest.approx(0.1)
    out = human_safety(np.array([0.0, np.nan, 0.021]))
    assert out.shape == (3,) and np.isnan(out[1])
    with pytest.raises(ValueError):
        human_safety(0.0, margin_m=0.0)


def test_object_safety() -> None:
    assert object_safety(3.0, 3.0) == 1.0
    assert object_safety(6.0, 3.0) == pytest.approx(0.005)  # off by F^: exp(ln(1 - c)) = 1 - c
    assert object_safety(0.0, 3.0) == pytest.approx(0.005)
    assert object_safety(4.5, 3.0) == pytest.approx(math.sqrt(0.005))  # off by F^/2
    assert object_safety(4.0, 2.0, c=0.9) == pytest.approx(0.1)
    out = object_safety([1.0, 2.0, np.nan], [2.0, 0.0, 1.0])
    assert out[0] == pytest.approx(math.sqrt(0.005)) and np.isnan(out[1:]).all()


def test_delivery_accuracy_edges() -> None:
    assert delivery_accuracy(0.0, 0.0) == 1.0
    assert delivery_accuracy(0.25, 0.1) == pytest.approx(0.5)
    assert delivery_accuracy(0.05, math.pi / 4 - 1e-9) == pytest.approx(0.9)
    assert delivery_accuracy(0.05, math.pi / 4) == 0.0  # beta = phi is not < phi
    assert delivery_accuracy(0.5, 0.0) == 0.0  # alpha = eta
    assert delivery_accuracy(0.6, 0.0) == 0.0
    assert delivery_accuracy(0.1, 0.3, eta_m=0.2, phi_rad=0.5) == pytest.approx(0.5)
    out = delivery_accuracy(np.array([0.1, np.nan]), 0.0)
    assert out[0] == pytest.approx(0.8) and np.isnan(out[1])


def test_grasp_force_and_effort_inverse() -> None:
    assert grasp_force_n(1.0) == pytest.approx(37.71)
    assert grasp_force_n(0.1, a_max=0.0, mu=0.5) == pytest.approx(1.962)
    f = np.array([0.3, 1.0, 25.395, 31.7325])
    eps = effort_from_force(f, 25.35, 0.045)  # the paper's gripper model
    assert eps[2] == pytest.approx(1.0) and eps[3] == pytest.approx(1.25)
    assert np.allclose(force_from_effort(eps, 25.35, 0.045), f)
    assert effort_from_force(0.045, 25.35, 0.045) == 0.0


def test_mass_bias() -> None:
    assert mass_bias(0.3, 0.2) == pytest.approx(0.5)
    assert mass_bias(0.1, 0.2) == pytest.approx(-0.5)
    assert np.isnan(mass_bias(0.1, 0.0))


def test_vectorised_broadcast() -> None:
    d = np.linspace(0, 0.05, 11).reshape(11, 1)
    c = np.array([0.9, 0.995])
    out = np.stack([scoring.human_safety(d[:, 0], c=ci) for ci in c], axis=1)
    assert out.shape == (11, 2) and np.all(np.diff(out, axis=0) > 0)
