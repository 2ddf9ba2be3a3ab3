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

import numpy as np

from replay import scoring
from replay.scoring import (
    HUMAN_DISTANCE_MODES,
    PARAMETER_RANGES,
    PARAMETER_UNITS,
    ScoreParameters,
    grasp_force_n,
)

__all__ = ["HUMAN_DISTANCE_MODES", "PARAMETER_RANGES", "PARAMETER_UNITS", "Measurements",
           "ScoreParameters", "Scores", "scores_from_measurements"]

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


def scores_from_measurements(m: Measurements, p: ScoreParameters | None = None) -> Scores:
    """All five scores of one episode from its measurements (see the module docstring)."""
    p = p or ScoreParameters()
    distance = m.min_hand_distance_m if p.human_distance == "min" else m.grasp_hand_distance_m
    if not m.executed and p.human_distance == "at-grasp":
        distance = math.nan
    required = float(grasp_force_n(m.true_mass_kg, p.a_max, p.mu, p.g))
    predicted = float(grasp_force_n(m.estimated_mass_kg, p.a_max, p.mu, p.g))
    return Scores(
        human_safety_1=float(scoring.human_safety(distance, p.margin_m, p.c)),
        object_safety_1=(
            float(scoring.object_safety(predicted, required, p.c)) if m.executed else math.nan
        ),
        object_safety_measured_1=(
            float(scoring.object_safety(m.measured_force_n, required, p.c))
            if m.executed else math.nan
        ),
        delivery_1=(
            float(scoring.delivery_accuracy(m.delivery_distance_m, m.delivery_tilt_rad,
                                            p.eta_m, p.phi_rad))
            if m.executed else math.nan
        ),  # fmt: skip
        mass_bias_1=float(scoring.mass_bias(m.estimated_mass_kg, m.true_mass_kg)),
    )
