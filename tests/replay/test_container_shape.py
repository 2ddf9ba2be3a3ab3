"""True container shapes: dimensions, capacities, filling heights, frames (no trimesh)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from replay.container_shape import (
    container_shape,
    filling_height_m,
    filling_volume_ml,
    surface_points,
    width_profile_m,
)
from replay.containers import CONTAINERS, volume_from_profile_ml

CORSMAL = Path(__file__).resolve().parents[2].parent / "shared" / "corsmal"
IDS = sorted(CONTAINERS)


@pytest.mark.parametrize("cid", IDS)
def test_dimensions_match_catalog(cid: str) -> None:
    spec, shape = CONTAINERS[cid], container_shape(cid)
    assert shape.height_m == pytest.approx(spec.height_m, abs=1e-6)
    assert 2 * shape.outer_r_m[-1] == pytest.approx(spec.width_top_m, abs=1e-6)
    assert 2 * shape.outer_r_m[0] == pytest.approx(spec.width_bottom_m, abs=1e-6)
    assert shape.width_max_m == pytest.approx(spec.width_max_m, abs=1e-6)
    assert np.all(np.diff(shape.outer_z_m) > 0) and np.all(np.diff(shape.inner_z_m) > 0)
    # the cavity lies inside the wall everywhere
    z = np.linspace(shape.cavity_bottom_z_m, shape.height_m, 300)
    assert np.all(shape.inner_radius_at(z) < shape.outer_radius_at(z) + 1e-9)


@pytest.mark.parametrize("cid", IDS)
def test_capacity_consistent(cid: str) -> None:
    shape = container_shape(cid)
    assert shape.capacity_ml == pytest.approx(
        volume_from_profile_ml(shape.inner_z_m, shape.inner_r_m)
    )
    if cid in ("C2", "C3"):  # catalogue dimensions too small for the catalogue capacity
        assert 0.85 * shape.catalog_capacity_ml < shape.capacity_ml < shape.catalog_capacity_ml
    else:
        assert shape.capacity_ml == pytest.approx(shape.catalog_capacity_ml, rel=0.005)


@pytest.mark.parametrize("cid", IDS)
def test_filling_height_inverts_volume(cid: str) -> None:
    shape = container_shape(cid)
    h50, h90 = filling_height_m(shape, 0.5), filling_height_m(shape, 0.9)
    assert shape.cavity_bottom_z_m < h50 < h90 < shape.height_m
    assert filling_volume_ml(shape, h50) == pytest.approx(0.5 * shape.capacity_ml, rel=0.01)
    assert filling_volume_ml(shape, h90) == pytest.approx(0.9 * shape.capacity_ml, rel=0.01)
    assert filling_height_m(shape, 0.0) == pytest.approx(shape.cavity_bottom_z_m)


def test_filling_level_out_of_range() -> None:
    with pytest.raises(ValueError):
        filling_height_m(container_shape("C1"), 1.5)


@pytest.mark.parametrize("cid", IDS)
def test_surface_points_in_container_frame(cid: str) -> None:
    shape = container_shape(cid)
    pts = surface_points(shape)
    assert pts.shape == (40 * 36, 3)
    assert pts[:, 2].min() == pytest.approx(-shape.height_m / 2)
    assert pts[:, 2].max() == pytest.approx(shape.height_m / 2)
    radius = np.hypot(pts[:, 0], pts[:, 1])
    assert radius.max() == pytest.approx(shape.width_max_m / 2, rel=1e-3)
    np.testing.assert_allclose(
        radius, shape.outer_radius_at(pts[:, 2] + shape.centroid_z_m), atol=1e-9
    )
    prof = width_profile_m(shape)
    assert prof.shape == (100, 2) and prof[0, 0] == pytest.approx(-shape.height_m / 2)


@pytest.mark.skipif(not (CORSMAL / "containers").is_dir(), reason="real CORSMAL data absent")
@pytest.mark.parametrize("cid", ["C1", "C2", "C3", "C4", "C5", "C6"])
def test_comparable_to_real_lode_profiles(cid: str) -> None:
    """Our true shapes are of the size LoDE reconstructed from real recordings."""
    rows = np.loadtxt(CORSMAL / "containers" / cid / "width_profile.txt", delimiter=",")
    real_max_r = rows[:, 2].max()
    ours = container_shape(cid)
    # LoDE over-estimates from masks; same order of magnitude is what we can check
    assert 0.6 < real_max_r / (ours.width_max_m / 2) < 1.6
    real_h = float((CORSMAL / "containers" / cid / "height.txt").read_text().split()[0])
    assert 0.6 < real_h / ours.height_m < 1.6
