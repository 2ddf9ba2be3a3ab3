"""Bad estimates input refused in one line (exit 2, no traceback, nothing written or lost):
truncated/empty estimates files, estimates of another recording, CSV rows with unphysical
quantities, nonsense ``simulate`` options, and output paths that cannot be written.

All of these are refused before any simulation starts, so the tests are quick."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from replay.cli import main
from replay.estimates import Estimates
from tests.clicheck import one_error_line

REPO = Path(__file__).resolve().parents[2]
DEMO = REPO / "recordings" / "demo"  # C4/s0_fi0_fu0_b0_l0
CLEAR = REPO / "recordings" / "clear_region"  # C5/s1_fi2_fu2_b0_l0
DEMO_ID = "C4/s0_fi0_fu0_b0_l0"

HEAD_2021 = (
    "Configuration ID,Container capacity,Container mass,Filling mass,None,Pasta,Rice,Water,"
    "Filling type,Empty,Half-full,Full,Filling level,Width at the top,Width at the bottom,"
    "Height,Object safety,Distance,Angle difference,Execution time"
)
ROW_OK = "1,520,12,-1,0,0,0,1,3,0,0,1,2,80,60,120,-1,-1,-1,-1"


# --- 1. truncated or empty estimates files ---------------------------------------------------
@pytest.mark.parametrize("kind", ["truncated", "empty"])
@pytest.mark.parametrize("verb", ["simulate --estimates", "simulate --estimator",
                                  "import-estimates"])
def test_truncated_or_empty_estimates_file_isone_error_line(estimates, tmp_path, capsys, kind,
                                                       verb):  # fmt: skip
    bad = tmp_path / f"{kind}.npz"
    bad.write_bytes(estimates.read_bytes()[:500] if kind == "truncated" else b"")
    out = tmp_path / "out"
    if verb == "import-estimates":
        argv = ["import-estimates", "oracle", "--estimates", str(bad), "--out", str(out / "x.npz")]
    elif verb == "simulate --estimates":
        argv = ["simulate", str(DEMO), "--estimates", str(bad), "--no-log", "--out", str(out)]
    else:
        argv = ["simulate", str(DEMO), "--estimator", f"npz:{bad}", "--no-log", "--out", str(out)]
    assert main(argv) == 2
    one_error_line(capsys, str(bad), kind if kind == "empty" else "truncated")
    assert not (out / "x.npz").exists() and not (out / "scores.json").exists()


# --- 2. estimates of another recording --------------------------------------------------------
def test_import_oracle_of_another_recording_is_refused(estimates, tmp_path, capsys):
    """--recording C5 with C4's estimates labelled C4's trajectories with C5's properties."""
    out = tmp_path / "x.npz"
    assert main(["import-estimates", "oracle", "--estimates", str(estimates), "--out", str(out),
                 "--recording", str(CLEAR)]) == 2  # fmt: skip
    one_error_line(capsys, "C5/s1_fi2_fu2_b0_l0", DEMO_ID)
    assert not out.exists()


def test_import_csv_with_another_recording_is_refused(estimates, tmp_path, capsys):
    csv = tmp_path / "team.csv"
    csv.write_text(HEAD_2021 + "\n" + ROW_OK + "\n")
    assert main(["import-estimates", str(csv), "--estimates", str(estimates), "--out",
                 str(tmp_path / "x.npz"), "--recording", str(CLEAR)]) == 2  # fmt: skip
    one_error_line(capsys, "C5/s1_fi2_fu2_b0_l0", DEMO_ID)


def test_simulate_refuses_estimates_of_another_recording(estimates, tmp_path, capsys):
    other = dataclasses.replace(Estimates.load(estimates), recording_id="C5/s1_fi2_fu2_b0_l0")
    path = other.save(tmp_path / "c5.npz")
    assert main(["simulate", str(DEMO), "--estimates", str(path), "--no-log", "--out",
                 str(tmp_path / "o")]) == 2  # fmt: skip
    one_error_line(capsys, "C5/s1_fi2_fu2_b0_l0", DEMO_ID)
    assert main(["simulate", "scripted:low", "--estimates", str(estimates), "--no-log", "--out",
                 str(tmp_path / "o2")]) == 2  # fmt: skip
    one_error_line(capsys, DEMO_ID, "scripted/low")
    assert not (tmp_path / "o2" / "scores.json").exists()


# --- 3. unphysical CSV quantities ---------------------------------------------------------------
@pytest.mark.parametrize(("row", "column"), [
    ("1,-520,-12,-1,0,0,0,1,3,0,0,1,2,80,60,120,-1,-1,-1,-1", "Container capacity"),
    ("1,520,-12,-1,0,0,0,1,3,0,0,1,2,80,60,120,-1,-1,-1,-1", "Container mass"),
    ("1,520,12,-1,0,0,0,1,3,0,0,1,2,80,60,-5,-1,-1,-1,-1", "Height"),
    ("1,520,12,-1,0,0,0,1,3,0,0,1,2,80,60,nan,-1,-1,-1,-1", "Height"),
    ("1,520,12,-1,0,0,0,1,3,0,0,1,2,inf,60,120,-1,-1,-1,-1", "Width at the top"),
    ("1,520,12,-7,0,0,0,1,3,0,0,1,2,80,60,120,-1,-1,-1,-1", "Filling mass"),
    ("1,520,12,-1,0,0,0,1.5,3,0,0,1,2,80,60,120,-1,-1,-1,-1", "Water"),
])  # fmt: skip
def test_csv_with_unphysical_quantity_is_refused(estimates, tmp_path, capsys, row, column):
    csv = tmp_path / "team.csv"
    csv.write_text(HEAD_2021 + "\n" + row + "\n")
    out = tmp_path / "x.npz"
    out.write_bytes(b"written before")
    assert main(["import-estimates", str(csv), "--estimates", str(estimates), "--out", str(out),
                 "--row", "1"]) == 2  # fmt: skip
    one_error_line(capsys, "team.csv line 2", f"column '{column}'")
    assert out.read_bytes() == b"written before"


def test_csv_with_physical_quantities_still_imports(estimates, tmp_path, capsys):
    csv = tmp_path / "team.csv"
    csv.write_text(HEAD_2021 + "\n" + ROW_OK + "\n"
                   "2,-1,-1,0,-1,-1,-1,-1,-1,-1,-1,-1,-1,,,,0,0,0,0\n")  # fmt: skip
    out = tmp_path / "x.npz"
    assert main(["import-estimates", str(csv), "--estimates", str(estimates), "--out", str(out),
                 "--row", "1"]) == 0  # fmt: skip
    est = Estimates.load(out)
    assert est.volume_ml == 520.0 and est.container_mass_kg == pytest.approx(0.012)
    assert est.height_m == pytest.approx(0.12)


def test_estimates_file_with_negative_mass_is_refused(estimates, tmp_path, capsys):
    bad = dataclasses.replace(Estimates.load(estimates), mass_kg=-0.48)
    path = bad.save(tmp_path / "neg.npz")
    assert main(["simulate", str(DEMO), "--estimates", str(path), "--no-log", "--out",
                 str(tmp_path / "o")]) == 2  # fmt: skip
    one_error_line(capsys, "neg.npz", "mass_kg")


# --- 4. simulate's numeric options -------------------------------------------------------------
@pytest.mark.parametrize(("option", "value"), [
    ("--solver-iterations", "-5"), ("--solver-iterations", "0"), ("--seed", "-1"),
])  # fmt: skip
def test_simulate_refuses_nonsense_numbers(estimates, tmp_path, capsys, option, value):
    out = tmp_path / "o"
    assert main(["simulate", str(DEMO), "--estimates", str(estimates), "--no-log", "--out",
                 str(out), option, value]) == 2  # fmt: skip
    one_error_line(capsys, f"{option} {value}", ">= ")
    assert not out.exists()


# --- 5. paths that cannot be used ----------------------------------------------------------------
def test_simulate_cache_dir_that_is_a_file(estimates, tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("keep\n")
    assert main(["simulate", str(DEMO), "--estimates", str(estimates), "--no-log", "--out",
                 str(tmp_path / "o"), "--cache-dir", str(afile)]) == 2  # fmt: skip
    one_error_line(capsys, "--cache-dir", str(afile))
    assert afile.read_text() == "keep\n" and not (tmp_path / "o").exists()


@pytest.mark.parametrize(("text", "needle"), [
    ("{\n", "not JSON"), ("[1, 2]\n", "not an effort model"),
    ('{"a": "x", "b": 0, "r2": 1}', "not an effort model"),
    ('{"a": -25, "b": 0, "r2": 1}', "must be finite and > 0"),
])  # fmt: skip
def test_simulate_bad_effort_model(estimates, tmp_path, capsys, text, needle):
    model = tmp_path / "BAD.json"
    model.write_text(text)
    assert main(["simulate", str(DEMO), "--estimates", str(estimates), "--no-log", "--out",
                 str(tmp_path / "o"), "--effort-model", str(model)]) == 2  # fmt: skip
    one_error_line(capsys, str(model), needle)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("where", ["afile/x.npz", "somedir/", "somedir", "/proc/x/y.npz"])
def test_import_estimates_unwritable_out(estimates, tmp_path, capsys, monkeypatch, where):
    monkeypatch.chdir(tmp_path)
    Path("afile").write_text("keep\n")
    Path("somedir").mkdir()
    assert main(["import-estimates", "oracle", "--estimates", str(estimates), "--out",
                 where]) == 2  # fmt: skip
    one_error_line(capsys, "--out")
    assert Path("afile").read_text() == "keep\n" and list(Path("somedir").iterdir()) == []
