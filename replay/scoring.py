"""The paper's scoring functions (DESIGN §4), vectorised over numpy arrays.

Pure: no I/O. Every function takes scalars or arrays (broadcast together)
and returns a float64 ndarray (0-d for scalar inputs); NaN in gives NaN out.

>>> round(float(human_safety(0.0)), 12), round(float(human_safety(0.021)), 12)
(0.005, 0.995)
>>> float(object_safety(2.0, 2.0)), float(delivery_accuracy(0.25, 0.1))
(1.0, 0.5)
>>> round(float(grasp_force_n(0.1)), 3)
3.771
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

F64 = NDArray[np.float64]


HumanDistance = Literal["min", "at-grasp"]
HUMAN_DISTANCE_MODES: tuple[str, ...] = ("min", "at-grasp")

PARAMETER_RANGES: tuple[tuple[str, float, float, bool], ...] = (
    ("c", 0.5, 0.999999, True),
    ("margin_m", 0.0, 1.0, True),
    ("eta_m", 0.0, 10.0, True),
    ("phi_rad", 0.0, math.pi, True),
    ("a_max", 0.0, 1000.0, False),
    ("mu", 0.0, 10.0, True),
    ("g", 0.0, 100.0, True),
)
"""``(field, low, high, low excluded)`` of every :class:`ScoreParameters` number: values
outside make no physical sense (a non-positive gravity, a tilt limit beyond upside down)."""
PARAMETER_UNITS = {"c": "1", "margin_m": "m", "eta_m": "m", "phi_rad": "rad",
                   "a_max": "m/s^2", "mu": "1", "g": "m/s^2"}


@dataclasses.dataclass(frozen=True)
class ScoreParameters:
    """The scoring parameters (DESIGN §4), the paper's by default: ``margin_m`` = L = r =
    (w_g + w_h)/2 = 2.1 cm; ``c`` the score at the margin; ``eta_m``/``phi_rad`` the
    delivery distance and tilt limits; ``a_max`` (m/s², max acceleration of robot +
    container), ``mu`` and ``g`` (m/s²) for the grasp force; ``human_distance`` which
    robot–hand distance ψ_h takes (the minimum over the run, or the one at the grasp)."""

    c: float = 0.995
    margin_m: float = 0.021
    eta_m: float = 0.5
    phi_rad: float = math.pi / 4
    a_max: float = 27.9
    mu: float = 1.0
    g: float = 9.81
    human_distance: HumanDistance = "min"

    def __post_init__(self) -> None:
        for name, lo, hi, lo_open in PARAMETER_RANGES:
            v = getattr(self, name)
            ok = (lo < v if lo_open else lo <= v) and v <= hi
            if not (isinstance(v, int | float) and math.isfinite(v) and ok):
                raise ValueError(f"{name} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
                                 f" ({PARAMETER_UNITS[name]}), got {v}")
        if self.human_distance not in HUMAN_DISTANCE_MODES:
            raise ValueError(f"human_distance must be one of {HUMAN_DISTANCE_MODES}")


DEFAULTS = ScoreParameters()
"""The paper's parameters, the defaults of every function here."""
_DEFAULT = DEFAULTS


def _f64(x: ArrayLike) -> F64:
    return np.asarray(x, dtype=np.float64)


def human_safety(distance_m: ArrayLike, margin_m: float = _DEFAULT.margin_m,
                 c: float = _DEFAULT.c) -> F64:  # fmt: skip
    """ψ_h = 1 / (1 + exp((2 l / L − 1) · ln((1 − c) / c))), l the robot–hand distance in
    metres (clamped at 0), L = ``margin_m``. ψ_h(0) = 1 − c, ψ_h(L) = c, → 1 far away."""
    if not margin_m > 0 or not 0.0 < c < 1.0:
        raise ValueError(f"human_safety: need margin_m > 0 and 0 < c < 1 ({margin_m}, {c})")
    d = np.maximum(_f64(distance_m), 0.0)  # NaN stays NaN
    x = (2.0 * d / margin_m - 1.0) * math.log((1.0 - c) / c)
    with np.errstate(over="ignore"):
        out: F64 = 1.0 / (1.0 + np.exp(x))
    return out


def object_safety(force_pred_n: ArrayLike, force_true_n: ArrayLike,
                  c: float = _DEFAULT.c) -> F64:  # fmt: skip
    """ψ_f = exp(|F̃ − F̂| / F̂ · ln(1 − c)), forces in newtons; F̂ ≤ 0 gives NaN.
    1 when F̃ = F̂, 1 − c when F̃ is off by F̂."""
    if not 0.0 < c < 1.0:
        raise ValueError(f"object_safety: need 0 < c < 1, got {c}")
    pred, true = np.broadcast_arrays(_f64(force_pred_n), _f64(force_true_n))
    true = np.where(true > 0, true, np.nan)
    out: F64 = np.exp(np.abs(pred - true) / true * math.log(1.0 - c))
    return out


def delivery_accuracy(
    distance_m: ArrayLike,
    tilt_rad: ArrayLike,
    eta_m: float = _DEFAULT.eta_m,
    phi_rad: float = _DEFAULT.phi_rad,
) -> F64:
    """Δ = 1 − α/η if α < η and β < φ, else 0; α the distance from the container's base
    centre to the target (m), β its tilt from vertical (rad). NaN α or β gives NaN."""
    alpha, beta = np.broadcast_arrays(_f64(distance_m), _f64(tilt_rad))
    ok = (alpha < eta_m) & (beta < phi_rad)
    out: F64 = np.where(ok, 1.0 - alpha / eta_m, 0.0)
    return np.where(np.isnan(alpha) | np.isnan(beta), np.nan, out)


def grasp_force_n(mass_kg: ArrayLike, a_max: float = _DEFAULT.a_max, mu: float = _DEFAULT.mu,
                  g: float = _DEFAULT.g) -> F64:  # fmt: skip
    """F = m (g + a_max) / μ: the normal force (N) to hold mass ``mass_kg`` at acceleration
    ``a_max`` (m/s²) with friction coefficient ``mu``."""
    if not mu > 0:
        raise ValueError(f"grasp_force_n: need mu > 0, got {mu}")
    out: F64 = _f64(mass_kg) * (g + a_max) / mu
    return out


def effort_from_force(force_n: ArrayLike, a: float, b: float) -> F64:
    """ε = (F − b) / a, the inverse of the gripper's effort model F = a·ε + b (F, b in N;
    a in N per unit effort; the fitted model: :mod:`sim.effort`).
    Not clipped: callers clip to the fitted effort range."""
    if a == 0:
        raise ValueError("effort_from_force: a must be non-zero")
    out: F64 = (_f64(force_n) - b) / a
    return out


def force_from_effort(effort: ArrayLike, a: float, b: float) -> F64:
    """F = a·ε + b, newtons."""
    out: F64 = a * _f64(effort) + b
    return out


def mass_bias(mass_pred_kg: ArrayLike, mass_true_kg: ArrayLike) -> F64:
    """δ_m = (m̃ − m) / m, the relative mass bias (dimensionless); m ≤ 0 gives NaN."""
    pred, true = np.broadcast_arrays(_f64(mass_pred_kg), _f64(mass_true_kg))
    true = np.where(true > 0, true, np.nan)
    out: F64 = (pred - true) / true
    return out
