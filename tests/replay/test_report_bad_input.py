"""Bad input to ``report``, ``batch``, ``import-estimates`` and the live options, refused in
one line (exit 2, no traceback, nothing written before lost): a report folder that is the
results folder itself or cannot be a folder, a batch.json that is not an object, CSV rows
that are not the recording's (or are ambiguous), a ``--row`` that is no id, and a bad
``--host``. All are refused before any work, so the tests are quick (no batch is run)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from replay import schema
from replay.cli import main
from replay.errors import InputError
from replay.estimates import Estimates
from tests.clicheck import one_error_line

REPO = Path(__file__).resolve().parents[2]
DEMO = REPO / "recordings" / "demo"  # C4/s0_fi0_fu0_b0_l0, no numeric configuration id
DEMO_ID = "C4/s0_fi0_fu0_b0_l0"
HEAD = "Configuration ID,Container capacity,Container mass"


@pytest.fixture
def results(tmp_path: Path) -> Path:
    """A results folder as a batch leaves it (batch.json, its own results table)."""
    res = tmp_path / "bg"
    res.mkdir()
    (res / "batch.json").write_text(json.dumps({
        "format": "handover-batch", "format_version": 1,
        "schema_version": schema.SCHEMA_VERSION, "dataset": str(DEMO)}))  # fmt: skip
    (res / "results.csv").write_text("the batch's own table\n")
    (res / "results.parquet").write_bytes(b"the batch's own parquet")
    return res


# --- 1. the report folder is the results folder ------------------------------------------------
@pytest.mark.parametrize("suffix", ["", "/", "/."])
def test_report_into_the_results_folder_is_refused(results, capsys, suffix):
    assert main(["report", str(results) + suffix, "--out", str(results), "--c", "0.6",
                 "--no-progress"]) == 2  # fmt: skip
    one_error_line(capsys, f"--out {results}", "results folder", "report")
    assert (results / "results.csv").read_text() == "the batch's own table\n"
    assert (results / "results.parquet").read_bytes() == b"the batch's own parquet"


# --- 2. a report folder that cannot be one -----------------------------------------------------
def test_report_into_a_file_or_an_uncreatable_folder_is_refused(results, tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("written before")
    assert main(["report", str(results), "--out", str(afile), "--no-progress"]) == 2
    one_error_line(capsys, f"--out {afile}", "is a file")
    assert afile.read_text() == "written before"
    assert main(["report", str(results), "--out", str(afile / "rep"), "--no-progress"]) == 2
    one_error_line(capsys, "--out", "cannot create the folder")


# --- 3. batch.json that is not an object -------------------------------------------------------
@pytest.mark.parametrize("text", ["[1, 2]", "7", '"x"', "null"])
def test_batch_json_not_an_object_isone_error_line(results, tmp_path, capsys, text):
    (results / "batch.json").write_text(text)
    assert main(["report", str(results), "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    one_error_line(capsys, str(results / "batch.json"), "not the batch's object")
    assert main(["batch", str(DEMO), "--out", str(results), "--no-progress"]) == 2
    one_error_line(capsys, str(results / "batch.json"), "not the batch's object")
    assert (results / "batch.json").read_text() == text


# --- 4. CSV rows that are not the recording's --------------------------------------------------
def test_one_row_csv_is_not_applied_to_a_recording_it_may_not_be_of(estimates, tmp_path,
                                                                    capsys):  # fmt: skip
    csv = tmp_path / "one.csv"
    csv.write_text(HEAD + "\n7,500,20\n")
    out = tmp_path / "i1" / "e.npz"
    assert main(["import-estimates", str(csv), "--estimates", str(estimates), "--recording",
                 str(DEMO), "--out", str(out)]) == 2  # fmt: skip
    one_error_line(capsys, "one.csv", DEMO_ID, "--row")
    assert not out.exists()
    assert main(["import-estimates", str(csv), "--estimates", str(estimates), "--recording",
                 str(DEMO), "--out", str(out), "--row", "7"]) == 0  # fmt: skip
    assert Estimates.load(out).volume_ml == 500.0


def test_one_row_csv_of_another_configuration_is_refused(tmp_path):
    from perception.importers import import_csv

    csv = tmp_path / "one.csv"
    csv.write_text(HEAD + "\n7,500,20\n")
    ours = Estimates.empty(DEMO_ID, 4, source="vision")
    with pytest.raises(InputError, match=r"one.csv: no row with id 8 for C4/.*\(ids: 7\)"):
        import_csv(csv, ours, annotation={"sequence": 8})
    assert import_csv(csv, ours, annotation={"sequence": 7}).volume_ml == 500.0
    assert import_csv(csv, ours, annotation={"sequence": 8}, row_id="7").volume_ml == 500.0


def test_duplicate_ids_are_refused(estimates, tmp_path, capsys):
    csv = tmp_path / "two.csv"
    csv.write_text(HEAD + "\n7,500,20\n7,300,20\n")
    out = tmp_path / "x.npz"
    out.write_bytes(b"written before")
    assert main(["import-estimates", str(csv), "--estimates", str(estimates), "--out", str(out),
                 "--row", "7"]) == 2  # fmt: skip
    one_error_line(capsys, "two.csv", "lines 2 and 3", "id 7")
    assert out.read_bytes() == b"written before"


# --- 5. a --row that is no id ------------------------------------------------------------------
@pytest.mark.parametrize("row", ["abc", "4,x", "7,7", "nan", ""])
def test_row_that_is_no_id_isone_error_line(estimates, tmp_path, capsys, row):
    csv = tmp_path / "two.csv"
    csv.write_text(HEAD + "\n7,500,20\n8,300,20\n")
    assert main(["import-estimates", str(csv), "--estimates", str(estimates), "--out",
                 str(tmp_path / "x.npz"), "--row", row]) == 2  # fmt: skip
    one_error_line(capsys, f"--row {row!r}", "two.csv")
    assert main(["import-estimates", str(csv), "--estimates", str(estimates), "--out",
                 str(tmp_path / "x.npz"), "--row", "9"]) == 2  # fmt: skip
    one_error_line(capsys, "--row 9", "ids: 7, 8")


# --- 6. the advice of run/batch --estimator csv: (no --row there) ------------------------------
def test_csv_estimator_advice_fits_run_and_batch(tmp_path):
    from replay.estimator import EstimatorOptions, load_estimator

    csv = tmp_path / "two.csv"
    csv.write_text(HEAD + "\n7,500,20\n8,300,20\n")
    given = Estimates.empty(DEMO_ID, 4, source="vision")
    options = EstimatorOptions(settings={"vision_estimates": lambda recording: given})
    with pytest.raises(InputError) as err:
        load_estimator(f"csv:{csv}", options).estimate(DEMO)
    text = str(err.value)
    assert "no --row" in text and "pass --row" not in text and "import-estimates" in text


# --- 7. a bad --host ---------------------------------------------------------------------------
@pytest.mark.parametrize("host", ["not a host", "203.0.113.7"])
def test_bad_host_is_named_not_the_port(host):
    from replay.log.foxglove_server import _listen_error

    text = _listen_error(host, 8765, RuntimeError("bind failed"))
    assert text.startswith(f"--host {host}: ") and "pick another port" not in text
    assert "127.0.0.1" in text


def test_busy_port_still_says_pick_another_port():
    from replay.log.foxglove_server import _listen_error

    assert "pick another port" in _listen_error("127.0.0.1", 8765, RuntimeError("in use"))


def test_bad_host_through_simulate_isone_error_line(estimates, tmp_path, capsys):
    pytest.importorskip("foxglove")
    out = tmp_path / "sim"
    assert main(["simulate", str(DEMO), "--estimates", str(estimates), "--serve-foxglove", "0",
                 "--host", "not a host", "--out", str(out)]) == 2  # fmt: skip
    one_error_line(capsys, "--host not a host", "not a host name or address")
