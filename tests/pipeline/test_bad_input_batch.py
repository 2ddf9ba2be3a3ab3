"""Bad input to ``batch``, ``report``, ``synth`` and ``train-filling``: one line on stderr
(``handover VERB: error: ...``), exit status 2, no traceback, nothing written before lost.

A broken finished folder of a batch (garbage ``DONE.json``, truncated log) is done again
by a resumed batch and named by ``report``, with advice that works. The batch here is one
sample recording (C4) with the oracle estimator: two simulations, a few seconds.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest

from pipeline.batch_plan import BatchConfig
from replay.cli import main
from replay.log import read_episode

RUN = "runs/oracle/sg/C4/s0_fi0_fu0_b0_l0"
OTHER = "runs/oracle/nosg/C4/s0_fi0_fu0_b0_l0"


def batch_args(dataset: Path, out: Path, *extra: str) -> list[str]:
    """``handover batch`` of the C4 sample recording with the oracle estimator."""
    return ["batch", str(dataset), "--out", str(out), "--estimator", "oracle",
            "--filter", "C4/*", "--no-progress", *extra]


@pytest.fixture(scope="module")
def finished_batch(sample_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished results folder (two runs), made once; tests work on copies."""
    from pipeline.batch import run_batch

    out = tmp_path_factory.mktemp("batch") / "res"
    summary = run_batch(BatchConfig(dataset=sample_dataset, out=out, estimators=("oracle",),
                                    filter=("C4/*",), progress=False))
    assert summary.done_runs == 2 and summary.failed_runs == 0
    return out


@pytest.fixture
def results(finished_batch: Path, tmp_path: Path) -> Path:
    """A private copy of the finished results folder."""
    out = tmp_path / "res"
    shutil.copytree(finished_batch, out)
    return out


def one_error_line(capsys: pytest.CaptureFixture[str], verb: str) -> str:
    """The captured stderr, asserted to be one ``handover VERB: error:`` line."""
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith(f"handover {verb}: error: "), err
    return err


def truncate(path: Path) -> None:
    """Cut ``path`` to half its size (a killed writer)."""
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


# -- 1. a garbage DONE.json -----------------------------------------------------------
def test_report_names_a_garbage_marker_and_says_what_to_do(
        results: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (results / RUN / "DONE.json").write_text("garbage{")
    code = main(["report", str(results), "--out", str(tmp_path / "rep"), "--no-progress"])
    err = one_error_line(capsys, "report")
    assert code == 2
    assert f"{results / RUN / 'DONE.json'}: unreadable completion marker" in err
    assert f"delete {results / RUN} and run 'handover batch " in err


def test_resumed_batch_runs_again_a_run_with_a_garbage_marker(
        results: Path, sample_dataset: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (results / RUN / "DONE.json").write_text("garbage{")
    other = (results / OTHER / "run.mcap").read_bytes()
    code = main(batch_args(sample_dataset, results))
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "1 done now, 1 finished before" in captured.out
    assert '"status": "ok"' in (results / RUN / "DONE.json").read_text()
    assert (results / OTHER / "run.mcap").read_bytes() == other  # finished work kept


# -- 2. a truncated run log -----------------------------------------------------------
def test_report_of_a_truncated_log_gives_advice_that_works(
        results: Path, sample_dataset: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    truncate(results / RUN / "run.mcap")
    code = main(["report", str(results), "--out", str(tmp_path / "rep"), "--no-progress"])
    err = one_error_line(capsys, "report")
    assert code == 2
    assert f"{results / RUN / 'run.mcap'}: truncated .mcap" in err
    assert "--allow-truncated" not in err  # report does not take it
    assert f"delete {results / RUN} and run 'handover batch {sample_dataset}" in err
    shutil.rmtree(results / RUN)  # the advice, followed
    assert main(batch_args(sample_dataset, results)) == 0
    assert main(["report", str(results), "--out", str(tmp_path / "rep"), "--no-progress"]) == 0


@pytest.mark.parametrize("log", ["run.mcap", "run.rrd"])
def test_resumed_batch_runs_again_a_run_with_a_truncated_log(
        log: str, results: Path, sample_dataset: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    from pipeline.batch_plan import log_complete

    truncate(results / RUN / log)
    assert not log_complete(results / RUN / log)
    code = main(batch_args(sample_dataset, results, "--retry-failed"))
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "1 done now, 1 finished before" in captured.out
    assert log_complete(results / RUN / log)
    assert read_episode(results / RUN / log).metadata["recording_id"] == "C4/s0_fi0_fu0_b0_l0"


# -- 3. batch --out that cannot be a folder --------------------------------------------
@pytest.mark.parametrize("where", ["a_file", "/proc/x"])
def test_batch_out_not_a_folder_is_one_line_before_work(
        where: str, sample_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import pipeline.batch

    def no_work(*_: Any, **__: Any) -> None:
        pytest.fail("the batch planned work for a bad --out")

    monkeypatch.setattr(pipeline.batch, "plan_recordings", no_work)
    afile = tmp_path / "afile"
    afile.write_text("keep")
    out = afile if where == "a_file" else Path(where)
    code = main(batch_args(sample_dataset, out))
    err = one_error_line(capsys, "batch")
    assert code == 2 and f"--out {out}: " in err
    assert afile.read_text() == "keep"


# -- 4. synth arguments ----------------------------------------------------------------
@pytest.mark.parametrize(("extra", "expected"), [
    (["--seed", "-1"], "--seed -1: use an integer from 0 to 2**63-1"),
    (["--frames", "0"], "--frames 0: need at least 8 frames"),
    (["--frames", "-5"], "--frames -5: need at least 8 frames"),
    (["--samples", "AFILE"], "is a file, not a folder"),
])
def test_synth_refuses_bad_arguments_up_front(
        extra: list[str], expected: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import sim.synth.generate
    import sim.synth.samples

    def no_render(*_: Any, **__: Any) -> None:
        pytest.fail("synth rendered despite a bad argument")

    monkeypatch.setattr(sim.synth.generate, "generate_batch", no_render)
    monkeypatch.setattr(sim.synth.samples, "write_samples", no_render)
    afile = tmp_path / "afile"
    afile.write_text("keep")
    extra = [str(afile) if a == "AFILE" else a for a in extra]
    code = main(["synth", "--out", str(tmp_path / "ds"), "--containers", "C1", "--fillings",
                 "empty", "--scenarios", "1", "--no-progress", *extra])
    err = one_error_line(capsys, "synth")
    assert code == 2 and expected in err, err
    assert afile.read_text() == "keep"


def test_synth_refuses_a_size_that_does_not_fit_in_memory(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["synth", "--out", str(tmp_path / "ds"), "--containers", "C1", "--size",
              "100000x100000"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "Traceback" not in err
    assert "--size '100000x100000': at most 3840x2160" in err.splitlines()[-1]
    assert not (tmp_path / "ds").exists()


# -- 5. train-filling --out --------------------------------------------------------------
@pytest.mark.parametrize("name", ["afile/x.pt", "afile/sub/x.pt", "."])
def test_train_filling_checks_its_output_path_before_training(
        name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import pipeline.training.train_filling as tf

    def no_training(*_: Any, **__: Any) -> None:
        pytest.fail("train-filling trained despite a bad --out")

    monkeypatch.setattr(tf, "train", no_training)
    (tmp_path / "afile").write_text("keep")
    code = main(["train-filling", "--out", str(tmp_path / name), "--no-progress"])
    err = one_error_line(capsys, "train-filling")
    assert code == 2 and f"--out {tmp_path / name}: " in err
    assert (tmp_path / "afile").read_text() == "keep"
