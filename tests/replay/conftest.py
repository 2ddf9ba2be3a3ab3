"""Fixtures of the replay tests."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from replay.estimates import Estimates

DEMO_ID = "C4/s0_fi0_fu0_b0_l0"
"""The recording of recordings/demo."""


@pytest.fixture
def estimates(tmp_path: Path) -> Path:
    """Estimates of the demo recording (C4, 4 frames, a 50 mm wide, 100 mm tall profile)."""
    prof = np.array([[-0.05, 0.025], [0.0, 0.025], [0.05, 0.025]])
    ang = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    pts = np.stack([(prof[:, 1:2] * np.cos(ang)).ravel(), (prof[:, 1:2] * np.sin(ang)).ravel(),
                    np.repeat(prof[:, 0], 8)], axis=1)  # fmt: skip
    est = dataclasses.replace(
        Estimates.empty(DEMO_ID, 4, source="vision"), width_profile_m=prof, shape_points_m=pts,
        width_top_m=0.05, width_bottom_m=0.05, width_max_m=0.05, height_m=0.1, volume_ml=196.0,
        container_mass_kg=0.01, filling_mass_kg=0.0, mass_kg=0.01, filling_class="empty",
    )  # fmt: skip
    return est.save(tmp_path / "estimates.npz")
