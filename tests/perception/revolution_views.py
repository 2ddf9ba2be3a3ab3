"""Silhouettes of solids of revolution through a real pinhole camera, for the single-view
tests (``perception.silhouette.render_revolution_mask``)."""

from __future__ import annotations

import math

import numpy as np

from perception.silhouette import render_revolution_mask
from replay.calibration import from_extrinsics

C1 = np.array([[0.0, 0.0435], [0.119, 0.049]])  # the red cup: 119 mm, 98 mm at the top
BOTTLE = np.array([[0.0, 0.04], [0.20, 0.04], [0.25, 0.015], [0.30, 0.015]])


def view(profile: np.ndarray, elevation_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """The profile's silhouette seen from 1 m at ``elevation_deg`` above the horizontal,
    looking at its middle (1500 px focal, 1280×720); ``roll_deg`` turns the camera about
    its optical axis."""
    th, ro = math.radians(elevation_deg), math.radians(roll_deg)
    r0 = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    rx = np.array([[1, 0, 0], [0, math.cos(th), -math.sin(th)], [0, math.sin(th), math.cos(th)]])
    rz = np.array([[math.cos(ro), -math.sin(ro), 0], [math.sin(ro), math.cos(ro), 0], [0, 0, 1]])
    rot = rz @ rx @ r0
    mid = 0.5 * float(profile[-1, 0])
    centre = np.array([0.0, -math.cos(th), mid + math.sin(th)])
    k = np.array([[1500.0, 0, 640], [0, 1500, 360], [0, 0, 1]])
    return render_revolution_mask(profile, np.zeros(3), from_extrinsics(k, rot, -rot @ centre))
