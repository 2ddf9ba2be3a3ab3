"""The rough edges of the replay verbs a new user hits (issue #13): output paths, same-named
inputs, truncated logs, nonsense parameters, progress bars, help, gating CI on findings,
file modes."""

from __future__ import annotations

import json
import os
import shutil
import stat
import tempfile
from pathlib import Path

import numpy as np
import pytest

from replay.cli import main
from replay.errors import InputError
from replay.files import (
    atomic_write_bytes,
    default_file_mode,
    output_dir,
    output_file,
    unique_stems,
)
from replay.scoring import ScoreParameters
from tests.clicheck import one_error_line
from tests.replay.handover_cases import Faults, write_case


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("edges")
    out = {name: write_case(d / name, "run", f, formats=("mcap",))["mcap"]
           for name, f in {"clean": Faults(), "slip": Faults(slip=True),
                           "tip": Faults(tip_over=True)}.items()}
    return out


# --- diagnose --fail-on --------------------------------------------------------------------
@pytest.mark.parametrize(("case", "fail_on", "code"), [
    ("clean", "warn", 0), ("clean", "error", 0),
    ("slip", "warn", 1), ("slip", "error", 0),  # a slip it survived is a warning
    ("tip", "error", 1), ("tip", None, 0),
])
def test_diagnose_fail_on_gates_on_severity(logs, capsys, case, fail_on, code):
    extra = ["--fail-on", fail_on] if fail_on else []
    assert main(["diagnose", str(logs[case]), *extra]) == code
    capsys.readouterr()


def test_unreadable_input_still_exits_2_with_fail_on(logs, tmp_path, capsys):
    bogus = tmp_path / "x.mcap"
    bogus.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    assert main(["diagnose", str(logs["tip"]), str(bogus), "--fail-on", "error"]) == 2
    capsys.readouterr()


# --- output paths --------------------------------------------------------------------------
@pytest.mark.parametrize("verb", ["rescore", "diagnose"])
def test_out_log_that_is_a_file_or_unwritable_isone_error_line(logs, tmp_path, capsys, verb):
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main([verb, str(logs["clean"]), "--out-log", str(afile)]) == 2
    one_error_line(capsys, "--out-log", "is a file")
    assert main([verb, str(logs["clean"]), "--out-log", "/proc/x"]) == 2
    one_error_line(capsys, "--out-log /proc/x", "cannot create")


def test_output_dir_refuses_a_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        with pytest.raises(Exception, match="not writable"):
            output_dir(ro)
    finally:
        ro.chmod(0o700)


@pytest.mark.parametrize(("where", "says"), [
    ("afile/x.npz", "afile is a file, not a folder"),
    ("afile/sub/x.npz", "afile is a file, not a folder"),
    ("adir", "names a folder; give the file to write, e.g. adir/estimates.npz"),
    ("new/", "names a folder"),
    ("/proc/x/y.npz", "cannot create"),
])  # fmt: skip
def test_output_file_is_checked_before_work(where, says, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("afile").write_text("keep")
    Path("adir").mkdir()
    with pytest.raises(InputError, match=f"--out {where}: .*{says}"):
        output_file(where, "--out", "estimates.npz")
    assert Path("afile").read_text() == "keep" and not Path("new").exists()
    assert output_file("deep/er/x.npz") == Path("deep/er/x.npz") and Path("deep/er").is_dir()


def test_same_named_runs_keep_both_derived_logs(logs, tmp_path, capsys):
    a, b = logs["clean"], logs["slip"]  # both are .../run.mcap
    assert a.name == b.name
    assert main(["rescore", str(a), str(b), "--out-log", str(tmp_path / "r")]) == 0
    table = capsys.readouterr().out
    assert "C1/s0_fi3_fu2_b0_l0" in table and "recording" in table.splitlines()[0]
    assert len(list((tmp_path / "r").glob("*-rescored.mcap"))) == 2
    assert main(["diagnose", str(a), str(b), "--out-log", str(tmp_path / "d")]) == 0
    assert "[C1/s0_fi3_fu2_b0_l0]" in capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "d").glob("*.mcap")) == [
        "clean-run-diagnosis.mcap", "slip-run-diagnosis.mcap"]


def test_unique_stems():
    assert unique_stems(["x/a/run.mcap", "y/a/run.mcap"]) == ["x-a-run", "y-a-run"]
    assert unique_stems(["a.mcap", "a.mcap"]) == ["a", "a-2"]


# --- truncated logs on every reading verb ---------------------------------------------------
def test_allow_truncated_on_every_verb_that_reads_logs(logs, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    data = logs["clean"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    verbs = {"rescore": ["rescore", str(cut)], "diagnose": ["diagnose", str(cut)],
             "compare": ["compare", str(logs["clean"]), str(cut)],
             "view": ["view", str(cut), "--work-dir", str(tmp_path / "v")],
             "inspect": ["inspect", str(cut)]}
    for verb, argv in verbs.items():
        assert main(argv) == 2, verb
        one_error_line(capsys, "--allow-truncated")
        code = main([*argv, "--allow-truncated"])
        err = capsys.readouterr().err
        # read: 0, or 1 (compare: the prefix differs), or a measurement the prefix lacks
        assert code in (0, 1) or ("--allow-truncated" not in err and "missing" in err), (verb, err)


# --- nonsense parameters ----------------------------------------------------------------------
@pytest.mark.parametrize(("flag", "value", "what"), [
    ("--g", "0", "g must be in (0, 100]"), ("--g", "-9.81", "g must be in"),
    ("--a-max", "-5", "a_max must be in [0, 1000]"), ("--phi-rad", "100", "phi_rad must be in"),
    ("--eta-m", "nan", "eta_m must be in"),
])
def test_nonsense_parameters_are_refused_with_the_range(logs, capsys, flag, value, what):
    assert main(["rescore", str(logs["clean"]), flag, value]) == 2
    one_error_line(capsys, what)


def test_unit_suffixed_spellings_and_old_aliases_agree(logs, capsys):
    assert main(["rescore", str(logs["clean"]), "--json", "--a-max-m-s2", "10",
                 "--g-m-s2", "9.7"]) == 0
    new = json.loads(capsys.readouterr().out)
    assert main(["rescore", str(logs["clean"]), "--json", "--a-max", "10", "--g", "9.7"]) == 0
    old = json.loads(capsys.readouterr().out)
    assert new["parameters"]["a_max"] == old["parameters"]["a_max"] == 10.0
    assert new["results"][0]["scores"] == old["results"][0]["scores"]
    with pytest.raises(ValueError):
        ScoreParameters(phi_rad=4.0)


# --- progress and help -------------------------------------------------------------------------
def test_no_progress_bar_on_a_pipe_and_no_progress_flag(logs, capsys):
    two = [str(logs["clean"]), str(logs["slip"])]
    assert main(["diagnose", *two]) == 0  # stderr is captured: not a terminal
    assert "diagnose:" not in capsys.readouterr().err
    assert main(["rescore", *two, "--no-progress"]) == 0
    assert main(["diagnose", *two, "--no-progress"]) == 0
    assert "%" not in capsys.readouterr().err


def test_top_level_help_describes_every_verb(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for verb, words in (("rescore", "re-score"), ("diagnose", "find failures"),
                        ("compare", "golden"), ("inspect", "entities")):
        line = next(x for x in out.splitlines() if x.strip().startswith(verb + " "))
        assert words in line, line
    # one style for every verb's line: lower-case, no full stop (as argparse's own help)
    listed = out.split("commands:")[1].split("Run 'handover")[0]
    for line in filter(None, (x.strip() for x in listed.splitlines())):
        verb, text = line.split(None, 1)
        first = text.split()[0]
        acronym = sum(c.isupper() for c in first) > 1  # LoDE
        assert text[0].islower() or acronym, line
        assert text.endswith("...") or not text.endswith("."), line


# --- view without a display ---------------------------------------------------------------
def test_view_without_display_says_the_frame_and_leaves_no_temp(logs, tmp_path, capsys,
                                                                 monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    assert main(["view", str(logs["clean"]), "--frame", "40"]) == 0
    out = capsys.readouterr().out
    assert "--frame 40" in out and "--work-dir" in out
    assert list(tmp.iterdir()) == []
    keep = tmp_path / "keep"
    assert main(["view", str(logs["clean"]), "--frame", "40", "--work-dir", str(keep)]) == 0
    out = capsys.readouterr().out
    assert "frame 40" in out and str(keep / "run.rrd") in out and (keep / "run.rrd").exists()
    shutil.rmtree(keep)


# --- file modes ------------------------------------------------------------------------------
def test_written_files_get_the_usual_mode(tmp_path):
    from replay.estimates import Estimates

    old = os.umask(0o022)
    try:
        atomic_write_bytes(tmp_path / "scores.json", b"{}\n")
        assert stat.S_IMODE((tmp_path / "scores.json").stat().st_mode) == 0o644
        assert default_file_mode() == 0o644
        path = Estimates.empty("x", n_frames=3).save(tmp_path / "estimates.npz")
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
    finally:
        os.umask(old)


def test_a_non_estimates_file_says_what_it_should_be(tmp_path, logs):
    from replay.errors import InputError
    from replay.estimates import Estimates

    pickled = tmp_path / "obj.npy"
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    for bad in (pickled, logs["clean"]):
        with pytest.raises(InputError) as err:
            Estimates.load(bad)
        msg = str(err.value)
        assert "allow_pickle" not in msg and "estimates.npz" in msg and "\n" not in msg


# --- a refused command leaves no folder behind ----------------------------------------------
def test_remove_if_empty_takes_back_only_the_empty_folders_it_is_given(tmp_path: Path) -> None:
    from replay.files import missing_folders, remove_if_empty

    made = missing_folders(tmp_path / "a" / "b" / "c")
    assert made == [tmp_path / "a" / "b" / "c", tmp_path / "a" / "b", tmp_path / "a"]
    (tmp_path / "a" / "b" / "c").mkdir(parents=True)
    (tmp_path / "a" / "kept.txt").write_text("x")  # a file in one of them: that one stays
    remove_if_empty(made)
    assert not (tmp_path / "a" / "b").exists() and (tmp_path / "a" / "kept.txt").exists()
    remove_if_empty(made)  # again: nothing there, nothing done
    assert missing_folders(tmp_path) == []


@pytest.mark.parametrize("argv", [
    ["rescore", "{missing}", "--out-log", "{out}"],
    ["diagnose", "{missing}", "--out-log", "{out}"],
    ["diagnose", "{missing}", "--explain", "{out}"],
    ["report", "{missing}", "--out", "{out}"],
])
def test_a_refused_replay_verb_leaves_no_output_folder(argv: list[str], tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "new" / "results"
    args = [a.format(missing=tmp_path / "nope.mcap", out=out) for a in argv]
    assert main(args) == 2
    assert not (tmp_path / "new").exists(), args
    capsys.readouterr()


def test_a_refused_verb_keeps_an_output_folder_that_was_there(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    assert main(["rescore", str(tmp_path / "nope.mcap"), "--out-log", str(out)]) == 2
    assert out.is_dir()
    capsys.readouterr()
