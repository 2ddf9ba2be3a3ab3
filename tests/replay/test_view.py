"""``handover view``: conversion, side-by-side combination, and the no-display path."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from replay import schema
from replay.cli import main
from replay.log import read_episode
from replay.testing import assert_matches_golden
from replay.view import has_display, prepare
from tests.replay.handover_cases import Faults, write_case


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("view")
    a = write_case(d, "a", Faults(images=True))
    b = write_case(d, "b", Faults(slip=True), formats=("mcap",))
    return {"rrd": a["rrd"], "mcap": a["mcap"], "b": b["mcap"]}


@pytest.fixture
def no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def test_has_display_reads_the_environment():
    assert not has_display({})
    assert has_display({"DISPLAY": ":0"}) and has_display({"WAYLAND_DISPLAY": "wayland-0"})


def test_without_display_prints_how_to_open_and_exits_0(logs, no_display, capsys, tmp_path):
    assert main(["view", str(logs["rrd"]), "--work-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "no display" in out and f"rerun {logs['rrd']}" in out and "--web-viewer" in out
    assert list(tmp_path.iterdir()) == []  # an .rrd is opened as it is


def test_one_mcap_is_converted_with_everything_in_it(logs, tmp_path):
    (rrd,) = prepare([logs["mcap"]], tmp_path)
    assert rrd.suffix == ".rrd" and rrd.parent == tmp_path
    assert_matches_golden(rrd, logs["mcap"])
    images = read_episode(rrd, entities=["world/cameras/view1/image"]).channels
    assert len(images["world/cameras/view1/image"]) == 90  # images kept for viewing


def test_two_logs_become_one_recording_under_prefixes(logs, no_display, capsys, tmp_path):
    assert main(["view", str(logs["rrd"]), str(logs["b"]), "--work-dir", str(tmp_path)]) == 0
    (combined,) = tmp_path.glob("*.rrd")
    assert str(combined) in capsys.readouterr().out
    ep = read_episode(combined)
    assert ep.metadata["combined"] == {"a": str(logs["rrd"]), "b": str(logs["b"])}
    for prefix, source in (("a", logs["rrd"]), ("b", logs["b"])):
        original = read_episode(source)
        scores = ep.require(f"{prefix}/{schema.SCORES.path}")
        assert scores.times_ns.tolist() == original.require(schema.SCORES).times_ns.tolist()
        forces = ep.require(f"{prefix}/{schema.CONTACT_FORCES.path}").values
        assert (forces == original.require(schema.CONTACT_FORCES).values).all()


def test_bad_input_exit_2(logs, tmp_path, capsys):
    junk = tmp_path / "junk.rrd"
    junk.write_text("nope")
    assert main(["view", str(junk)]) == 2
    assert main(["view", str(logs["rrd"]), str(logs["b"]), str(logs["mcap"])]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and str(junk) in err[0]


def test_viewer_env_gives_the_viewer_an_ffmpeg_for_h264(tmp_path):
    """No ffmpeg on PATH (a fresh machine): the pinned imageio-ffmpeg build is linked as
    ``ffmpeg`` first on the viewer's PATH and runs; an ffmpeg already there is kept."""
    import subprocess

    from replay.view import bundled_ffmpeg, viewer_env

    assert bundled_ffmpeg() is not None, "imageio-ffmpeg (pinned in pyproject.toml) is missing"
    env = viewer_env(tmp_path / "w", {"PATH": "/nonexistent"})
    first = env["PATH"].split(os.pathsep)[0]
    assert Path(first, "ffmpeg").resolve() == bundled_ffmpeg().resolve()
    assert env["PATH"].endswith("/nonexistent")
    out = subprocess.run(["ffmpeg", "-hide_banner", "-decoders"], env=env, capture_output=True,
                         text=True, timeout=60, check=True).stdout
    assert " h264 " in out
    again = viewer_env(tmp_path / "w", env)  # an ffmpeg on PATH: left as it is
    assert again["PATH"] == env["PATH"]
