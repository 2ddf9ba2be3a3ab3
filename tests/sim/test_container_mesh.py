"""Meshes of the true container shapes: watertight, with the profiles' volumes."""

from __future__ import annotations

import pytest

from replay.container_shape import container_shape
from replay.containers import CONTAINERS
from sim.container_mesh import container_mesh, filling_mesh, outer_solid_mesh

IDS = sorted(CONTAINERS)


@pytest.mark.parametrize("cid", IDS)
def test_meshes_watertight_with_expected_volume(cid: str) -> None:
    shape = container_shape(cid)
    solid = outer_solid_mesh(shape, sections=96)
    wall = container_mesh(shape, sections=96)
    assert solid.is_watertight and wall.is_watertight
    # the cavity is the difference (polygonal sections under-estimate a little)
    cavity_ml = (solid.volume - wall.volume) * 1e6
    assert cavity_ml == pytest.approx(shape.capacity_ml, rel=0.01)
    lo, hi = solid.bounds
    assert lo[2] == pytest.approx(-shape.height_m / 2) and hi[2] == pytest.approx(
        shape.height_m / 2
    )


@pytest.mark.parametrize("cid", IDS)
def test_filling_mesh_inside_the_cavity(cid: str) -> None:
    shape = container_shape(cid)
    assert filling_mesh(shape, 0.0) is None
    body = filling_mesh(shape, 0.9)
    assert body is not None and body.is_watertight
    assert body.volume * 1e6 < 0.9 * shape.capacity_ml
