"""Robot model (URDF from DH), kinematics, container body and effort calibration."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from replay.container_shape import container_shape, surface_points
from sim import kinematics as kin
from sim.calibrate import calibrate, write_calibration
from sim.container_body import (
    CONCAVITY_RATIO,
    convex_parts,
    create_container_body,
    mesh_from_points,
)
from sim.scene import HOME_JOINTS_RAD, SceneConfig, build_scene


def test_urdf_forward_kinematics_matches_the_dh_model_and_ik_inverts_it() -> None:
    scene = build_scene(SceneConfig(solver_iterations=10))
    try:
        base = scene.base_transform
        rng = np.random.default_rng(0)
        for _ in range(5):
            q = np.asarray(HOME_JOINTS_RAD) + rng.uniform(-0.4, 0.4, 6)
            for j, v in zip(scene.arm_joints, q, strict=True):
                p.resetJointState(scene.robot, j, float(v), physicsClientId=scene.client)
            np.testing.assert_allclose(scene.tcp_pose()[0], kin.fk(q, base)[:3, 3], atol=1e-6)
        target = np.array([0.0, 0.0, 0.28])
        q = scene.ik(target, np.asarray(HOME_JOINTS_RAD))
        for _ in range(3):
            q = scene.ik(target, q)
        assert np.linalg.norm(kin.fk(q, base)[:3, 3] - target) < 1e-4
        assert np.all(np.abs(q) <= 2 * np.pi)
    finally:
        scene.close()


def test_container_bodies_true_mass_real_inertia_and_cached_decomposition(tmp_path: Path) -> None:
    cup = mesh_from_points(surface_points(container_shape("C1")))
    assert cup.is_watertight
    parts = convex_parts(cup, tmp_path)
    assert not parts.decomposed and len(parts.parts) == 1
    glass = mesh_from_points(surface_points(container_shape("C5")))
    dec = convex_parts(glass, tmp_path)
    assert dec.decomposed and len(dec.parts) > 1 and len(list(tmp_path.rglob("*.npz"))) == 1
    again = convex_parts(glass, tmp_path)  # from the cache
    assert [v.tobytes() for v, _ in again.parts] == [v.tobytes() for v, _ in dec.parts]
    cid = p.connect(p.DIRECT)
    try:
        body = create_container_body(cid, dec, 0.3, np.array([0, 0, 1.0]), np.array([0, 0, 0, 1.0]))
        info = p.getDynamicsInfo(body.body_id, -1, physicsClientId=cid)
        assert info[0] == 0.3
        inertia = np.asarray(info[2])
        assert np.all(inertia < 1e-2) and np.all(inertia > 1e-6)  # a real glass, not 1 kg m^2
        np.testing.assert_allclose(body.centroid_pose()[0], [0, 0, 1.0], atol=1e-9)
    finally:
        p.disconnect(cid)


def test_effort_calibration_fits_a_line(tmp_path: Path) -> None:
    cal = calibrate(n_efforts=5, solver_iterations=30)
    assert cal.r2 >= 0.99
    assert 10 < cal.a < 50
    png = write_calibration(cal, tmp_path / "effort.json")
    doc = json.loads((tmp_path / "effort.json").read_text())
    assert doc["a"] == cal.a and doc["paper"] == {"a": 25.35, "b": 0.045}
    assert png.exists() and png.stat().st_size > 1000


def test_committed_effort_model_is_the_default_and_fits() -> None:
    from sim.effort import DEFAULT_MODEL_PATH, load_effort_model

    model = load_effort_model()
    assert DEFAULT_MODEL_PATH.exists() and model.r2 >= 0.99
    assert 0.01 <= model.effort_for(5.0) <= 1.25


CORSMAL = Path(__file__).resolve().parents[2].parent / "shared" / "corsmal" / "containers"


@pytest.mark.skipif(not CORSMAL.exists(), reason="real CORSMAL LoDE clouds absent")
def test_real_lode_clouds_give_watertight_meshes_cups_stay_convex(tmp_path: Path) -> None:
    for cid, concave in (("C1", False), ("C4", False), ("C6", True)):
        cloud = np.loadtxt(next((CORSMAL / cid).glob("*_pc_f0.csv")), delimiter=",")
        mesh = mesh_from_points(cloud)
        assert mesh.is_watertight and mesh.volume > 0
        ratio = mesh.convex_hull.volume / mesh.volume
        assert (ratio > CONCAVITY_RATIO) == concave, (cid, ratio)


def test_band_radius_profile_is_what_the_simulated_body_presents_to_the_pads(
    tmp_path: Path,
) -> None:
    """A pad of the gripper's size held beside the real PyBullet body, at several heights and
    around it, finds the body as far out as the profile says (within a fraction of a mm):
    the profile is the width the pads meet — the convex parts' fill of concavities and the
    collision margin included — which the container's radius at the pads' centre height
    under-states for a cup widening upwards (C1)."""
    from sim.container_body import band_radius_profile

    cid = "C1"
    from sim.robot_model import PAD_HEIGHT_M, PAD_LENGTH_M, PAD_THICKNESS_M

    shape = container_shape(cid)
    parts = convex_parts(mesh_from_points(surface_points(shape)), tmp_path)
    prof = band_radius_profile(parts, PAD_HEIGHT_M)
    assert np.all(np.diff(prof[:, 0]) > 0)
    cid_ = p.connect(p.DIRECT)
    try:
        body = create_container_body(cid_, parts, 0.1, np.zeros(3), np.array([0, 0, 0, 1.0]))
        half = [PAD_THICKNESS_M / 2, PAD_LENGTH_M / 2, PAD_HEIGHT_M / 2]
        pad = p.createMultiBody(0, p.createCollisionShape(p.GEOM_BOX, halfExtents=half,
                                                          physicsClientId=cid_),
                                physicsClientId=cid_)  # fmt: skip

        def touches(z: float, ang: float, away: float) -> bool:
            centre = (away + PAD_THICKNESS_M / 2) * np.array([np.cos(ang), np.sin(ang), 0])
            p.resetBasePositionAndOrientation(
                pad, (centre + [0, 0, z]).tolist(), p.getQuaternionFromEuler([0, 0, ang]),
                physicsClientId=cid_)  # fmt: skip
            return bool(p.getClosestPoints(body.body_id, pad, 0.0, physicsClientId=cid_))

        for z in np.linspace(-0.3, 0.3, 7) * shape.height_m:
            reach = []
            for ang in np.linspace(0, 2 * np.pi, 12, endpoint=False):
                lo, hi = 0.0, 0.1  # the pad's inner face from the axis: touching at lo
                for _ in range(16):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if touches(float(z), float(ang), mid) else (lo, mid)
                reach.append(lo)
            band = float(np.interp(z, prof[:, 0], prof[:, 1]))
            assert band - 1e-3 <= max(reach) <= band + 3e-4, (z, max(reach), band)
        # widening upwards: the pads' top edge meets more than the radius at their centre
        r_z = float(shape.outer_radius_at(shape.centroid_z_m))
        assert float(np.interp(0.0, prof[:, 0], prof[:, 1])) > r_z + 0.002
    finally:
        p.disconnect(cid_)
