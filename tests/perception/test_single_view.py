"""Single-view silhouette geometry of a solid of revolution (perception.single_view), on
silhouettes rendered by perception.silhouette through a real pinhole camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.single_view import (
    axis_tilt,
    rim_arc_px,
    silhouette_geometry,
    solid_height_px,
    upright,
)
from tests.perception.revolution_views import BOTTLE, C1
from tests.perception.revolution_views import view as _view


@pytest.mark.parametrize("elevation_deg", [0, 15, 30, 45])
def test_the_rim_ellipse_gives_the_height_of_a_cup_seen_from_above(elevation_deg: float) -> None:
    true_ratio = 0.119 / 0.098
    g = silhouette_geometry(_view(C1, elevation_deg))
    raw = g.height_px / g.width_px / true_ratio - 1
    solid = g.solid_height_px / g.width_px / true_ratio - 1
    assert abs(solid) < 0.05, (raw, solid)
    if elevation_deg >= 30:  # the silhouette alone is > 15 % too tall there
        assert raw > 0.15 and abs(solid) < abs(raw) / 3
    assert g.sin_elevation == pytest.approx(math.sin(math.radians(elevation_deg)), abs=0.1)


def test_a_bottle_has_no_rim_and_is_taken_as_a_side_view() -> None:
    g = silhouette_geometry(_view(BOTTLE, 20))
    assert g.sin_elevation == 0.0 and g.rim_arc_px == 0.0
    assert g.solid_height_px == g.height_px


def test_upright_undoes_the_tilt_of_a_held_cup() -> None:
    m = _view(C1, 30, roll_deg=15)
    assert abs(axis_tilt(m)) == pytest.approx(math.tan(math.radians(15)), abs=0.05)
    turned, tilt = upright(m)
    assert abs(axis_tilt(turned)) < 0.03 and tilt != 0.0
    assert abs(int(turned.sum()) - int(m.sum())) < 0.03 * m.sum()
    straight = silhouette_geometry(_view(C1, 30))
    g = silhouette_geometry(m, turn_upright=True)
    assert g.solid_height_px / g.width_px == pytest.approx(
        straight.solid_height_px / straight.width_px, rel=0.04)
    assert g.sin_elevation == pytest.approx(straight.sin_elevation, abs=0.08)
    # not turned, the slanted rim's rows read as a much steeper view
    assert silhouette_geometry(m).sin_elevation > straight.sin_elevation + 0.15


def test_the_formulas_on_exact_numbers() -> None:
    # orthographic: H 100, top 80, base 60 px at 30° -> H_sil = 100·cos + 70·sin
    s = 0.5
    h_sil = 100 * math.sqrt(1 - s * s) + 40 * s + 30 * s
    assert solid_height_px(h_sil, 40 * s, 60.0, s) == pytest.approx(100.0)
    assert solid_height_px(120.0, 0.0, 60.0, 0.0) == 120.0
    # an ellipse's upper half, a = 50, b = 20: its chords' widths give b back
    y = np.arange(0, 21, dtype=np.float64)
    w = 100 * np.sqrt(np.clip(1 - ((20 - y) / 20) ** 2, 0, 1))
    assert rim_arc_px(y, w) == pytest.approx(20.0, abs=1.0)
    assert math.isnan(silhouette_geometry(np.zeros((5, 5), bool)).height_px)


@pytest.mark.parametrize("radius_px", [3, 6])
def test_rounded_mask_corners_are_not_read_as_a_rim(radius_px: int) -> None:
    """Our masks' corners are rounded (the network's 4–5 × upsampling): a cup and a tall
    tumbler seen from 0–40° above, their silhouettes opened with a disc of ``radius_px``,
    still give the height within 7 % (measured at most 5.6 %, the tumbler at 40°, which
    is −5.6 % sharp too: perspective), and no false rim: sin θ stays within 0.15 of the
    sharp silhouette's."""
    import cv2

    tumbler = np.array([[0.0, 0.035], [0.13, 0.037]])
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1,) * 2)
    for profile in (C1, tumbler):
        true = float(profile[-1, 0] / (2 * profile[:, 1].max()))
        for elevation_deg in (0, 5, 10, 20, 30, 40):
            m = cv2.morphologyEx(_view(profile, elevation_deg).astype(np.uint8),
                                 cv2.MORPH_OPEN, disc) > 0
            g = silhouette_geometry(m)
            sharp = silhouette_geometry(_view(profile, elevation_deg))
            assert abs(g.solid_height_px / g.width_px / true - 1) < 0.07, (elevation_deg, g)
            assert abs(g.sin_elevation - sharp.sin_elevation) < 0.15, (elevation_deg, g)
