"""Bad input to the what-if commands (``resimulate``, ``branch``, ``sweep``, ``diagnose
--explain``): one line ``error: ...`` on stderr and exit 2, never a traceback or a silently
wrong score, and nothing written before lost (sim.whatif, replay.explain)."""

from __future__ import annotations

import argparse
import json
import math
import shutil
from pathlib import Path

import pytest

from replay.cli import main
from replay.diagnose import diagnose
from replay.errors import InputError
from replay.explain import BranchCommand, explain, load_branch_command
from replay.log import read_episode
from replay.sim_inputs import inputs_from_episode
from sim.whatif import BranchChanges, branch
from tests.replay.handover_cases import REPO

GOLDEN = REPO / "recordings" / "golden"
SHORT = GOLDEN / "scripted_low.mcap"
"""45 recorded frames; the run goes on to frame 186 with the person's last pose held."""


def _one_line_error(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.fixture
def no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    """Any simulation (``sim.whatif._run``) fails the test: bad input is refused before."""

    def _run(*args: object, **kwargs: object) -> None:
        raise AssertionError("simulated although the input was bad")

    monkeypatch.setattr("sim.whatif._run", _run)


def test_explain_changes_the_hands_at_a_recorded_frame(tmp_path: Path) -> None:
    """no_region's NE finding is at frame 270, after the 210 recorded frames (the run holds
    the person's last pose for 2 s): its hand candidates branch a little before the
    recording ends, not at 265 (where there are no hands to change: an IndexError)."""
    golden = GOLDEN / "no_region.mcap"
    recorded = inputs_from_episode(read_episode(golden)).estimates.n_frames
    real = load_branch_command()
    tried: list[argparse.Namespace] = []

    def fake_run(ns: argparse.Namespace) -> int:  # the parent again, without simulating
        tried.append(ns)
        Path(ns.out).mkdir(parents=True)
        shutil.copy(golden, Path(ns.out) / "run.mcap")
        return 0

    found = diagnose(read_episode(golden))
    items = explain(golden, found, tmp_path / "ex", BranchCommand(real.parser, fake_run))
    ne = [e for e in items if e.finding.kind == "not_executed"]
    assert ne and ne[0].finding.frame_start >= recorded
    assert {e.at_frame for e in ne} == {recorded - 5}
    assert all(e.at_frame < recorded for e in items)
    assert [ns.at_frame for ns in tried] == [e.at_frame for e in items]


@pytest.mark.slow
def test_explain_on_the_no_region_golden(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """The shipped golden explains end to end (it ended in an IndexError): moving the hands
    down from frame 205 gets the grasp executed."""
    code = main(["diagnose", str(GOLDEN / "no_region.mcap"), "--json",
                 "--explain", str(tmp_path / "ex")])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0
    (result,) = json.loads(out)["results"]
    by = {(e["kind"], e["change"]): e for e in result["explanations"]}
    offset = by[("not_executed", "--hand-offset 0,0,-0.06")]
    assert offset["at_frame"] == 205 and offset["avoided"] and offset["outcome"] == "delivered"
    assert by[("not_executed", "--freeze-hand")]["at_frame"] == 205
    assert Path(offset["branch_log"]).is_file()


def test_a_hand_change_past_the_recording_names_the_range(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_simulation: None,
) -> None:  # fmt: skip
    """--freeze-hand at a frame of the run past the recorded ones was an IndexError, and
    --hand-offset there silently changed nothing; both are refused naming frames 0-44."""
    for change in (["--freeze-hand"], ["--hand-offset", "0,0,0.05"]):
        code = main(["branch", str(SHORT), "--at-frame", "100", *change,
                     "--out", str(tmp_path / "b")])  # fmt: skip
        assert code == 2
        _one_line_error(capsys, "--at-frame 100", change[0], "frames 0-44")
    assert not (tmp_path / "b").exists()
    with pytest.raises(InputError, match="frames 0-44"):
        branch(SHORT, 45, BranchChanges(estimator="oracle", recording="x"), tmp_path / "b")


def test_out_holding_the_parent_log_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_simulation: None,
) -> None:  # fmt: skip
    """--out that would replace the log being branched from (or re-simulated, or a sweep
    folder that holds it): one line, exit 2, the parent's logs and scores unchanged."""
    parent = tmp_path / "p"
    parent.mkdir()
    shutil.copy(SHORT, parent / "run.mcap")
    (parent / "scores.json").write_text('{"parent": true}\n')
    swept = tmp_path / "s" / "gain=0.3"
    swept.mkdir(parents=True)
    shutil.copy(SHORT, swept / "run.mcap")
    before = {p: p.read_bytes() for p in (*parent.iterdir(), swept / "run.mcap")}
    for argv in (["branch", str(parent / "run.mcap"), "--at-frame", "10", "--freeze-hand",
                  "--out", str(parent)],
                 ["resimulate", str(parent / "run.mcap"), "--out", f"{parent}/"],
                 ["sweep", str(swept / "run.mcap"), "--at-frame", "10", "--set",
                  "gain=0.3,0.5", "--out", str(tmp_path / "s"), "--workers", "1"]):
        assert main(argv) == 2, argv
        _one_line_error(capsys, "would overwrite", "give another output folder")
    assert {p: p.read_bytes() for p in before} == before
    assert sorted(p.name for p in parent.iterdir()) == ["run.mcap", "scores.json"]


@pytest.mark.parametrize("argv", [
    ["branch", "--hand-offset", "nan,0,0"],
    ["branch", "--hand-offset", "0,inf,0"],
    ["branch", "--set", "gain=nan"],
    ["branch", "--set", "max_speed_m_s=inf"],
    ["branch", "--set", "close_steps=50.5"],
    ["sweep", "--set", "gain=0.3,nan"],
    ["sweep", "--set", "gain=-inf,0.3"],
    ["sweep", "--set", "gain=0.3,0.30"],
])  # fmt: skip
def test_non_finite_what_if_values_are_refused(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str], no_simulation: None,
) -> None:  # fmt: skip
    """A NaN hand offset ran and scored; every numeric what-if value must be a finite
    number (a whole one for a step count), and two sweep values may not share a folder."""
    verb, *rest = argv
    out = tmp_path / "b"
    code = main([verb, str(SHORT), "--at-frame", "10", *rest, "--out", str(out)])
    assert code == 2
    _one_line_error(capsys, rest[0])
    assert not out.exists() or not any(out.iterdir())


def test_non_finite_changes_are_refused_by_the_library(tmp_path: Path,
                                                       no_simulation: None) -> None:
    """``sim.whatif.branch`` checks its changes itself (explain and scripts call it too)."""
    for changes in (BranchChanges(hand_offset_m=(math.nan, 0.0, 0.0)),
                    BranchChanges(parameters=(("gain", math.inf),))):  # fmt: skip
        with pytest.raises(InputError, match="finite"):
            branch(SHORT, 10, changes, tmp_path / "b")


@pytest.mark.parametrize("verb", ["resimulate", "branch", "sweep"])
def test_out_that_cannot_be_made_fails_before_any_simulation(
    verb: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], no_simulation: None,
) -> None:  # fmt: skip
    """--out an existing file, or a folder under one: one line and exit 2 before the
    simulation (it was a FileExistsError / NotADirectoryError traceback after it)."""
    afile = tmp_path / "afile"
    afile.write_text("kept\n")
    extra = {"resimulate": [], "branch": ["--at-frame", "10", "--freeze-hand"],
             "sweep": ["--at-frame", "10", "--set", "gain=0.3,0.4", "--workers", "1"]}[verb]
    for out in (afile, afile / "sub"):
        assert main([verb, str(SHORT), *extra, "--out", str(out)]) == 2
        _one_line_error(capsys, f"--out {out}")
    assert afile.read_text() == "kept\n"
