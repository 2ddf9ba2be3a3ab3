"""Importers: both challenge CSV formats, -1 keeps ours, the oracle, on our trajectories."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from perception.importers import import_csv, import_oracle, parse_csv_text, rescale_profile
from replay.errors import InputError
from replay.estimates import Estimates

HEAD_2021 = (
    "Configuration ID,Container capacity,Container mass,Filling mass,None,Pasta,Rice,Water,"
    "Filling type,Empty,Half-full,Full,Filling level,Width at the top,Width at the bottom,"
    "Height,Object safety,Distance,Angle difference,Execution time"
)


def _ours() -> Estimates:
    est = Estimates.empty("C1/s0_fi3_fu2_b0_l0", n_frames=4, source="vision")
    rng = np.random.default_rng(0)
    prof = np.array([[-0.06, 0.03], [0.0, 0.04], [0.06, 0.05]])
    ang = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    pts = np.stack([(prof[:, 1:2] * np.cos(ang)).ravel(), (prof[:, 1:2] * np.sin(ang)).ravel(),
                    np.repeat(prof[:, 0], 8)], axis=1)  # fmt: skip
    import dataclasses

    return dataclasses.replace(
        est, centroid_m=rng.normal(size=(4, 3)), width_profile_m=prof, shape_points_m=pts,
        width_top_m=0.1, width_bottom_m=0.06, width_max_m=0.1, height_m=0.12, volume_ml=600.0,
        container_mass_kg=0.01, filling_mass_kg=0.3, mass_kg=0.31, filling_class="water50",
    )  # fmt: skip


def test_2021_row_replaces_properties_and_keeps_trajectories(tmp_path: Path) -> None:
    csv = tmp_path / "team_a.csv"
    csv.write_text(HEAD_2021 + "\n"
                   "7,520,12,-1,0.1,0.1,0.1,0.7,3,0.0,0.2,0.8,2,98,-1,119,-1,-1,-1,-1\n"
                   "8,100,1,1,1,0,0,0,0,1,0,0,0,50,40,80,-1,-1,-1,-1\n")  # fmt: skip
    ours = _ours()
    new = import_csv(csv, ours, annotation={"sequence": 7})
    np.testing.assert_array_equal(new.centroid_m, ours.centroid_m)
    assert new.source == "csv:team_a" and new.volume_ml == 520.0
    assert new.container_mass_kg == pytest.approx(0.012)
    assert new.filling_class == "water90"
    assert new.filling_mass_kg == pytest.approx(0.9 * 520 * 1.0 / 1000)  # -1: from type/level
    assert new.width_top_m == pytest.approx(0.098) and new.width_bottom_m == ours.width_bottom_m
    assert new.height_m == pytest.approx(0.119)
    assert new.width_profile_m[-1, 1] * 2 == pytest.approx(0.098)
    assert np.ptp(new.shape_points_m[:, 2]) == pytest.approx(0.119)
    picked = import_csv(csv, ours, row_id="8")
    assert picked.filling_class == "empty" and picked.filling_mass_kg == pytest.approx(0.001)


def test_2020_row_and_errors(tmp_path: Path) -> None:
    csv = tmp_path / "old.csv"
    csv.write_text("Container ID,Sequence,Filling type,Filling level,Container Capacity\n"
                   "1,3,1,1,500\n1,4,-1,-1,-1\n")  # fmt: skip
    new = import_csv(csv, _ours(), annotation={"sequence": 3})
    assert new.filling_class == "pasta50" and new.volume_ml == 500.0
    assert new.filling_mass_kg == pytest.approx(0.5 * 500 * 0.41 / 1000)
    kept = import_csv(csv, _ours(), annotation={"sequence": 4})
    assert kept.filling_class == "water50" and kept.volume_ml == 600.0
    with pytest.raises(InputError, match="old.csv: no row"):
        import_csv(csv, _ours(), annotation={"sequence": 9})
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(InputError, match="bad.csv: not a CORSMAL challenge CSV"):
        import_csv(bad, _ours())
    rows = parse_csv_text(HEAD_2021 + "\n1,-1,-1,-1,-1,-1,-1,-1,-1,-1,-1,-1,-1,-1,-1,-1,0,0,0,0\n")
    assert np.isnan(rows[0]["capacity_ml"])


def test_oracle_uses_the_truth() -> None:
    prof = np.array([[-0.0595, 0.0305], [0.0595, 0.049]])
    new = import_oracle(_ours(), "C1", None, prof)
    assert new.source == "oracle" and new.filling_class == "water90"
    assert new.mass_kg == pytest.approx(0.010 + 0.9 * 0.520)
    np.testing.assert_array_equal(new.width_profile_m, prof)
    assert rescale_profile(np.zeros((0, 2)), 0.1, 0.06, 0.12).shape == (40, 2)


def test_oracle_from_ground_truth_keeps_our_trajectories(tiny_recording) -> None:  # type: ignore[no-untyped-def]
    from replay.dataset import GroundTruth

    gt = GroundTruth.load(tiny_recording.ground_truth, masks=False)
    import dataclasses

    ours = dataclasses.replace(
        Estimates.empty("C1/s0_fi3_fu2_b0_l0", gt.n_frames, source="vision"),
        centroid_m=np.ones((gt.n_frames, 3)),
    )
    new = import_oracle(ours, "C1", {"filling_type": "water", "filling_level": 0.9,
                                     "mass_kg": 0.478}, ground_truth=gt)  # fmt: skip
    assert new.source == "oracle" and new.filling_class == "water90"
    assert new.mass_kg == pytest.approx(0.478)
    np.testing.assert_array_equal(new.centroid_m, ours.centroid_m)
    np.testing.assert_array_equal(new.width_profile_m, gt.width_profile_m)


def test_rescaled_profile_does_not_blow_up_a_tapered_base() -> None:
    """A visual hull's base tapers over its last millimetres (here 44 → 58 mm across in the
    lowest 15 %): scaling to a CSV's 57 mm bottom by the lowest sample alone made the lower
    body 77 mm wide under a 65 mm top. The end bands' widest radii set the scale; the ends
    take the CSV's widths."""
    z = np.linspace(-0.047, 0.047, 13)
    r = np.array([21.8, 24.6, 29.1, 32.4, 33.4, 33.4, 34.0, 38.0, 38.1, 40.3, 42.2, 42.1,
                  42.4]) / 1000  # fmt: skip
    out = rescale_profile(np.stack([z, r], axis=1), 0.065, 0.057, 0.095)
    assert 2 * out[0, 1] == pytest.approx(0.057) and 2 * out[-1, 1] == pytest.approx(0.065)
    assert np.ptp(out[:, 0]) == pytest.approx(0.095)
    assert 2 * out[:, 1].max() < 0.065 * 1.1  # before: 0.077
