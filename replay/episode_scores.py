"""Safety and delivery scores of one episode from its raw measurements (DESIGN §4).

The one implementation both the live simulator and ``handover rescore`` call:
the simulator passes the values it logs, rescore the values it reads back,
so default parameters reproduce the logged :data:`replay.schema.SCORES`
exactly. Pure: no I/O, no logging. The formulas themselves are :mod:`replay.scoring`'s;
this module picks the measurements and parameters of one episode.

* ψ_h = 1 / (1 + exp((2 l / L − 1) · ln((1 − c) / c))), l the robot–hand
  distance (the minimum over the run, or the value at the grasp), L = margin;
* F̂ = m (g + a_max) / μ at the true mass, F̃ the same at the estimated mass;
  ψ_f = exp(|F̃ − F̂| / F̂ · ln(1 − c)); ψ̄_f uses the measured normal force;
* Δ = 1 − α / η if α < η and β < φ, else 0;
* δ_m = (m̃ − m) / m, the relative mass bias.

Without a grasp (NE) ψ_f, ψ̄_f and Δ are NaN; ψ_h at-grasp is NaN too.

>>> p = ScoreParameters()
>>> round(human_safety(p.margin_m, p.margin_m, p.c), 3)
0.995
>>> m = Measurements(estimated_mass_kg=0.1, true_mass_kg=0.1, min_hand_distance_m=0.05,
...                  grasp_hand_distance_m=0.06, measured_force_n=3.776,
...                  delivery_distance_m=0.05, delivery_tilt_rad=0.1, executed=True)
>>> s = scores_from_measurements(m, p)
>>> s.object_safety_1, round(s.delivery_1, 3), s.mass_bias_1
(1.0, 0.9, 0.0)
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np

from replay import scoring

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
    """Scoring parameters (DESIGN §4); units in the names, ``c`` and ``mu`` dimensionless."""

    c: float = scoring.DEFAULTS.c
    margin_m: float = scoring.DEFAULTS.margin_m  # L = r = (w_g + w_h) / 2
    eta_m: float = scoring.DEFAULTS.eta_m
    phi_rad: float = scoring.DEFAULTS.phi_rad
    a_max: float = scoring.DEFAULTS.a_max  # m/s², max acceleration of robot + container
    mu: float = scoring.DEFAULTS.mu
    g: float = scoring.DEFAULTS.g  # m/s²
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


@dataclasses.dataclass(frozen=True)
class Measurements:
    """The raw measurements the scores need (NaN where not measured)."""

    estimated_mass_kg: float  # m̃, container + filling
    true_mass_kg: float  # m
    min_hand_distance_m: float  # min over the run of the closest robot–hand distance
    grasp_hand_distance_m: float  # closest robot–hand distance at the grasp
    measured_force_n: float  # normal force on the container after releasing the person's hold
    delivery_distance_m: float  # α
    delivery_tilt_rad: float  # β
    executed: bool  # a grasp was executed


@dataclasses.dataclass(frozen=True)
class Scores:
    """ψ_h, ψ_f, ψ̄_f, Δ, δ_m — the fields of :data:`replay.schema.SCORES`, in order."""

    human_safety_1: float
    object_safety_1: float
    object_safety_measured_1: float
    delivery_1: float
    mass_bias_1: float

    def as_array(self) -> np.ndarray:
        """The SCORES row, float64 ``(5,)``."""
        return np.array(dataclasses.astuple(self), dtype=np.float64)


def human_safety(distance_m: float, margin_m: float, c: float) -> float:
    """ψ_h for a robot–hand distance (m, clamped at 0); NaN in, NaN out."""
    return float(scoring.human_safety(distance_m, margin_m, c))


def grasp_force_n(mass_kg: float, p: ScoreParameters) -> float:
    """F = m (g + a_max) / μ, newtons."""
    return float(scoring.grasp_force_n(mass_kg, p.a_max, p.mu, p.g))


def object_safety(force_n: float, required_n: float, c: float) -> float:
    """ψ_f = exp(|F − F̂| / F̂ · ln(1 − c)); NaN when either force is NaN or F̂ ≤ 0."""
    return float(scoring.object_safety(force_n, required_n, c))


def delivery(distance_m: float, tilt_rad: float, eta_m: float, phi_rad: float) -> float:
    """Δ = 1 − α/η if α < η and β < φ, else 0; NaN when α or β is NaN."""
    return float(scoring.delivery_accuracy(distance_m, tilt_rad, eta_m, phi_rad))


def mass_bias(estimated_kg: float, true_kg: float) -> float:
    """δ_m = (m̃ − m) / m; NaN when the true mass is unknown or not positive."""
    return float(scoring.mass_bias(estimated_kg, true_kg))


def scores_from_measurements(m: Measurements, p: ScoreParameters | None = None) -> Scores:
    """All five scores of one episode from its measurements (see the module docstring)."""
    p = p or ScoreParameters()
    distance = m.min_hand_distance_m if p.human_distance == "min" else m.grasp_hand_distance_m
    if not m.executed and p.human_distance == "at-grasp":
        distance = math.nan
    required = grasp_force_n(m.true_mass_kg, p)
    predicted = grasp_force_n(m.estimated_mass_kg, p)
    return Scores(
        human_safety_1=human_safety(distance, p.margin_m, p.c),
        object_safety_1=object_safety(predicted, required, p.c) if m.executed else math.nan,
        object_safety_measured_1=(
            object_safety(m.measured_force_n, required, p.c) if m.executed else math.nan
        ),
        delivery_1=(
            delivery(m.delivery_distance_m, m.delivery_tilt_rad, p.eta_m, p.phi_rad)
            if m.executed else math.nan
        ),
        mass_bias_1=mass_bias(m.estimated_mass_kg, m.true_mass_kg),
    )
