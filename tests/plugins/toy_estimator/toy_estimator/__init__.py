"""A toy perception for the ``handover.estimators`` plug-in test: the recording's true
trajectories and shape, with the total mass over-estimated by a factor (``toy:FACTOR``,
default 1.5) — the kind of error whose effect on the safety scores one wants to see.
It logs its mass estimate per frame and an event, as a real perception would."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from replay import schema
from replay.estimates import Estimates
from replay.estimator import EstimatorOptions, OracleEstimator
from replay.log import RunLog


class MassBiasEstimator:
    """True estimates with the mass times ``factor``."""

    source = "toy"

    def __init__(self, factor: float) -> None:
        self.factor = factor

    def estimate(self, recording: str | Path, log: RunLog | None = None) -> Estimates:
        """The oracle's estimates, mass_kg × factor; the masses logged per frame."""
        est = OracleEstimator().estimate(recording)
        est = dataclasses.replace(est, source=self.source, mass_kg=est.mass_kg * self.factor)
        if log is not None:
            row = np.array([est.container_mass_kg, est.filling_mass_kg, est.mass_kg])
            for f in range(est.n_frames):
                log.log(schema.MASS_ESTIMATE, row, frame=f)
            log.event("phase", frame=0, stage="toy_estimator", factor=self.factor)
        return est


def make_estimator(argument: str | None, options: EstimatorOptions) -> MassBiasEstimator:
    """Factory of ``toy`` / ``toy:FACTOR``."""
    return MassBiasEstimator(float(argument) if argument else 1.5)
