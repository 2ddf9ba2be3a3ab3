"""The shared records: estimates file, dataset layout, containers, CLI dispatch."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from replay import schema
from replay.containers import (
    CONTAINERS,
    FEASIBLE_FILLINGS,
    filling_class,
    parse_ccm_name,
    parse_filling_class,
    total_mass_kg,
    volume_from_profile_ml,
)
from replay.dataset import GroundTruth, RecordingPaths, resolve_recording, write_annotations
from replay.errors import InputError
from replay.estimates import Estimates


def test_estimates_round_trip_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    est = Estimates.empty("C1/s0_fi3_fu2_b0_l0", n_frames=5, source="vision")
    est = type(est)(**{**est.__dict__, "centroid_m": rng.normal(size=(5, 3)),
                       "shape_points_m": rng.normal(size=(40, 3)), "mass_kg": 0.478,
                       "filling_class": "water90"})
    path = est.save(tmp_path / "sub" / "estimates.npz")
    back = Estimates.load(path)
    assert back.filling_class == "water90" and back.mass_kg == 0.478
    np.testing.assert_array_equal(back.centroid_m, est.centroid_m)
    np.testing.assert_array_equal(back.shape_points_m, est.shape_points_m)
    assert list(tmp_path.joinpath("sub").iterdir()) == [path]  # no temp files left


def test_estimates_refuses_bad_shapes_and_files(tmp_path: Path) -> None:
    est = Estimates.empty("x", n_frames=4)
    with pytest.raises(ValueError, match="hands_m"):
        type(est)(**{**est.__dict__, "hands_m": np.zeros((4, 2, 20, 3))})
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="bad.npz"):
        Estimates.load(bad)
    with pytest.raises(InputError, match="not found"):
        Estimates.load(tmp_path / "missing.npz")


def test_mass_follows_the_paper() -> None:
    c1 = CONTAINERS["C1"]
    # m = m_C + lambda V rho: 10 g + 0.9 * 520 mL * 1.0 g/mL
    assert total_mass_kg(c1, "water", 0.9) == pytest.approx(0.010 + 0.468)
    assert total_mass_kg(c1, "pasta", 0.5) == pytest.approx(0.010 + 0.5 * 520 * 0.41 / 1000)
    assert total_mass_kg(c1, "none", 0.0) == pytest.approx(0.010)
    assert len(FEASIBLE_FILLINGS) == 7
    for ftype, level in FEASIBLE_FILLINGS:
        label = filling_class(ftype, level)
        assert label in schema.FILLING_CLASSES
        assert parse_filling_class(label) == (ftype, level)


def test_ccm_names_parse_and_reject() -> None:
    name = parse_ccm_name("s1_fi2_fu1_b0_l0_c2.mp4")
    assert (name.scenario, name.filling_type, name.filling_level, name.camera) == (
        1, "rice", 0.5, 2)
    assert name.with_camera(1) == "s1_fi2_fu1_b0_l0_c1"
    with pytest.raises(ValueError):
        parse_ccm_name("video.mp4")
    with pytest.raises(ValueError):
        parse_ccm_name("s0_fi7_fu1_b0_l0")


def test_volume_by_slicing_of_a_cylinder() -> None:
    z = np.linspace(0, 0.1, 11)
    r = np.full_like(z, 0.03)
    assert volume_from_profile_ml(z, r) == pytest.approx(np.pi * 0.03**2 * 0.1 * 1e6)


def test_timelines_align() -> None:
    for f in range(0, 20000, 7):
        assert schema.ns_to_frame(schema.frame_to_ns(f)) == f
        assert schema.step_to_ns(f * schema.STEPS_PER_FRAME) == schema.frame_to_ns(f)
    assert schema.ns_to_frame(schema.step_to_ns(7)) == 0
    assert schema.ns_to_frame(schema.step_to_ns(8)) == 1


def test_every_entity_path_is_unique_and_lowercase() -> None:
    paths = [e.path for e in schema.concrete_entities()]
    assert len(paths) == len(set(paths))
    assert all(p == p.lower() and " " not in p for p in paths)
    for e in schema.concrete_entities():
        if e.kind is schema.Kind.VECTOR:
            assert e.fields and all(f.rsplit("_", 1)[-1] in
                                    {"m", "rad", "n", "kg", "ml", "s", "hz", "1"} for f in e.fields)


def test_dataset_layout_and_resolution(tmp_path: Path) -> None:
    rec = RecordingPaths(tmp_path, "C4", "s0_fi1_fu2_b0_l0")
    rec.video(1).parent.mkdir(parents=True)
    rec.video(1).write_bytes(b"")
    assert resolve_recording(tmp_path).recording_id == "C4/s0_fi1_fu2_b0_l0"
    assert resolve_recording(rec.video(1)) == rec
    assert resolve_recording(tmp_path / "C4" / "s0_fi1_fu2_b0_l0") == rec
    with pytest.raises(InputError, match="not a recording"):
        resolve_recording(tmp_path / "nothing_here")
    write_annotations(tmp_path, [{"recording_id": rec.recording_id, "mass_kg": 0.3}])
    assert (tmp_path / "annotations.json").exists()


def test_ground_truth_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    t = 3
    gt = GroundTruth(
        container_pose=rng.normal(size=(t, 7)), jug_pose=rng.normal(size=(t, 7)),
        hands_m=rng.normal(size=(t, 2, 21, 3)), hands_px=rng.normal(size=(t, 2, 2, 21, 2)),
        hands_visible=rng.random((t, 2, 2, 21)) > 0.5,
        container_masks=rng.random((t, 2, 9, 13)) > 0.5,
        jug_masks=rng.random((t, 2, 9, 13)) > 0.5,
        container_points_m=rng.normal(size=(30, 3)), width_profile_m=rng.normal(size=(8, 2)),
    )
    gt.save(tmp_path / "gt.npz")
    back = GroundTruth.load(tmp_path / "gt.npz")
    np.testing.assert_array_equal(back.container_masks, gt.container_masks)
    np.testing.assert_array_equal(back.hands_px, gt.hands_px)
    assert GroundTruth.load(tmp_path / "gt.npz", masks=False).container_masks.size == 0


def test_replay_commands_never_import_the_simulator_or_torch() -> None:
    code = (
        "import sys; from replay import cli; cli._available(); "
        "import replay.schema, replay.estimates, replay.dataset; "
        "bad = [m for m in ('sim', 'perception', 'pybullet', 'torch') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_unknown_command_is_one_line_exit_2() -> None:
    proc = subprocess.run([sys.executable, "-m", "replay.cli", "nope"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "unknown command" in proc.stderr
