"""Bad log files give one LogReadError line naming the file; a killed writer
leaves a readable prefix."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from mcap.writer import Writer

from replay import schema
from replay.cli import main
from replay.errors import LogReadError
from replay.log import RunLog, read_episode
from tests.logcheck import check_mcap, verify_rrd

rr.set_strict_mode(True)
REPO = Path(__file__).resolve().parents[2]


def _small_log(out: Path, n_frames: int = 5) -> None:
    with RunLog(out, recording_id="C1/faults", seed=1) as log:
        for f in range(n_frames):
            log.log(schema.FILLING_DECISION, "empty", frame=f)
            for s in range(f * 8, f * 8 + 8):
                log.log(schema.ROBOT_JOINTS, np.full(6, float(s)), step=s)


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("good")
    _small_log(out, 40)
    verify_rrd(out / "run.rrd")
    check_mcap(out / "run.mcap", strict_order=True)
    return out


def _one_line_error(path: Path, match: str, **kw: object) -> str:
    with pytest.raises(LogReadError) as info:
        read_episode(path, **kw)  # type: ignore[arg-type]
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg, msg
    assert match in msg, msg
    return msg


@pytest.mark.parametrize("suffix", ["rrd", "mcap"])
def test_missing_and_empty(tmp_path: Path, suffix: str) -> None:
    _one_line_error(tmp_path / f"nope.{suffix}", "no such file")
    empty = tmp_path / f"empty.{suffix}"
    empty.write_bytes(b"")
    _one_line_error(empty, "empty file")
    _one_line_error(tmp_path, "not a file")


def test_wrong_format(tmp_path: Path) -> None:
    from PIL import Image

    png = tmp_path / "photo.rrd"
    Image.new("RGB", (4, 4)).save(png, format="PNG")
    _one_line_error(png, "not a Rerun .rrd or MCAP file")


@pytest.mark.parametrize("suffix", ["rrd", "mcap"])
def test_truncated_needs_allow_truncated(good: Path, tmp_path: Path, suffix: str) -> None:
    data = (good / f"run.{suffix}").read_bytes()
    cut = tmp_path / f"cut.{suffix}"
    cut.write_bytes(data[: len(data) * 2 // 3])
    msg = _one_line_error(cut, "truncated")
    assert "allow_truncated=True" in msg
    ep = read_episode(cut, allow_truncated=True)
    assert ep.truncated and ep.metadata["recording_id"] == "C1/faults"
    joints = ep.channels["robot/joints"].values
    assert 0 < len(joints) <= 320
    assert np.array_equal(joints[:, 0], np.arange(len(joints)))  # a prefix, in order
    tiny = tmp_path / f"tiny.{suffix}"
    tiny.write_bytes(data[:10])
    with pytest.raises(LogReadError):
        read_episode(tiny, allow_truncated=True)


def test_corrupt_mcap_chunk_and_summary(good: Path, tmp_path: Path) -> None:
    data = (good / "run.mcap").read_bytes()
    for frac in (0.2, 0.5, 0.95):
        bad = bytearray(data)
        i = int(len(bad) * frac)
        bad[i : i + 32] = bytes(b ^ 0x5A for b in bad[i : i + 32])
        path = tmp_path / f"bad{frac}.mcap"
        path.write_bytes(bytes(bad))
        # chunks and the summary are CRC-checked on every read; every byte (message
        # indexes too) when everything is read, as `handover inspect` does
        _one_line_error(path, "corrupt .mcap", include_heavy=True)


def test_corrupt_rrd_framing_and_payload(good: Path, tmp_path: Path) -> None:
    data = bytearray((good / "run.rrd").read_bytes())
    framing = bytearray(data)
    framing[12:20] = b"\xff" * 8  # first message header
    path = tmp_path / "framing.rrd"
    path.write_bytes(bytes(framing))
    # a complete file is read through its footer's manifest (message offsets), so the
    # header is never looked at and the values are exactly the logged ones ...
    ep = read_episode(path)
    assert np.array_equal(ep.channels["robot/joints"].values[:, 0], np.arange(320))
    # ... a file without its footer is read by walking the framing: corrupt
    path.write_bytes(bytes(framing[: len(framing) * 2 // 3]))
    _one_line_error(path, "corrupt .rrd", allow_truncated=True)
    tail = bytearray(data)
    i = len(tail) - 200  # inside the footer manifest (CRC-checked by rerun)
    tail[i : i + 32] = bytes(b ^ 0x5A for b in tail[i : i + 32])
    path = tmp_path / "manifest.rrd"
    path.write_bytes(bytes(tail))
    _one_line_error(path, "corrupt .rrd")


def test_foreign_files(tmp_path: Path) -> None:
    foreign = tmp_path / "other.mcap"
    with foreign.open("wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, 0, b"{}", 0)
        w.finish()
    _one_line_error(foreign, "not a handover run log")
    rec = rr.RecordingStream("someone_else", recording_id="x")
    rec.save(str(tmp_path / "other.rrd"))
    rec.log("points", rr.Points3D([[0, 0, 0]]))
    rec.disconnect()
    _one_line_error(tmp_path / "other.rrd", "not a handover run log")


@pytest.mark.parametrize("suffix", ["rrd", "mcap"])
def test_schema_major_mismatch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                               suffix: str) -> None:  # fmt: skip
    monkeypatch.setattr(schema, "SCHEMA_VERSION", "2.0")
    _small_log(tmp_path)
    monkeypatch.setattr(schema, "SCHEMA_VERSION", "1.0")
    _one_line_error(tmp_path / f"run.{suffix}", "schema version 2.0")


def test_inspect_cli_bad_input_one_line_exit_2(
    tmp_path: Path, good: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"0" * 100)
    assert main(["inspect", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "x.mcap" in err and "Traceback" not in err
    cut = tmp_path / "cut.mcap"
    cut.write_bytes((good / "run.mcap").read_bytes()[:3000])
    assert main(["inspect", str(cut)]) == 2
    assert "--allow-truncated" in capsys.readouterr().err
    assert main(["inspect", str(cut), "--allow-truncated", "--json"]) == 0
    assert '"truncated": true' in capsys.readouterr().out
    # the real console script, in a subprocess: one line on stderr, exit 2, no traceback
    proc = subprocess.run([str(Path(sys.executable).parent / "handover"), "inspect", str(bad)],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr


def test_inspect_lists_entities(good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(good / "run.rrd")]) == 0
    out = capsys.readouterr().out
    assert "robot/joints" in out and "320" in out and "C1/faults" in out


CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    from replay import schema
    from replay.log import RunLog
    log = RunLog(sys.argv[1], recording_id="C1/kill", seed=0)
    log.log_static(schema.entity(schema.CAMERA_VIDEO, view="view1"), "av1")
    for f in range(95):
        log.log(schema.FILLING_DECISION, "empty", frame=f)
        log.log(schema.entity(schema.CAMERA_VIDEO, view="view1"), bytes([f % 256]) * 50, frame=f)
        for s in range(f * 8, f * 8 + 8):
            log.log(schema.ROBOT_JOINTS, np.full(6, float(s)), step=s)
    print("ready", flush=True)
    time.sleep(120)
""")


def test_sigkill_leaves_readable_prefix(tmp_path: Path) -> None:
    """A writer SIGKILLed while stalled: the .mcap keeps every whole second of sim time
    (>= 90 of 95 frames), the .rrd everything logged more than RRD_FLUSH_EVERY_S ago."""
    from replay.log.api import RRD_FLUSH_EVERY_S

    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path)], stdout=subprocess.PIPE,
                            text=True, cwd=REPO)  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        time.sleep(RRD_FLUSH_EVERY_S + 1.0)  # the writer stalls; its flusher does not
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    prefixes = {}
    for suffix in ("rrd", "mcap"):
        path = tmp_path / f"run.{suffix}"
        _one_line_error(path, "truncated")
        ep = read_episode(path, allow_truncated=True, include_heavy=True)
        joints = ep.channels["robot/joints"].values
        assert len(joints) >= 90 * 8 and np.array_equal(joints[:, 0], np.arange(len(joints)))
        assert len(ep.channels["world/cameras/view1/video"]) >= 90
        prefixes[suffix] = len(joints)
    assert prefixes["rrd"] == 95 * 8  # all of it: the flusher wrote it while the writer slept


def test_exception_in_stage_still_closes_both_files(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="stage failed"), RunLog(tmp_path, seed=3) as log:
        log.log(schema.ROBOT_JOINTS, np.zeros(6), step=5)
        raise RuntimeError("stage failed")
    verify_rrd(tmp_path / "run.rrd")
    check_mcap(tmp_path / "run.mcap", strict_order=True)
    for suffix in ("rrd", "mcap"):
        ep = read_episode(tmp_path / f"run.{suffix}")
        assert not ep.truncated
        (event,) = ep.channels["events"].values
        assert event.name == "error" and event.level == "error"
        assert event.detail == {"type": "RuntimeError", "message": "stage failed"}
        assert ep.channels["events"].times_ns[0] == schema.step_to_ns(5)


def test_reading_scalars_never_touches_video_chunks(tmp_path: Path) -> None:
    """Corrupt every chunk holding video: scalars still read (those chunks are never
    decompressed), asking for the video reports the corruption."""
    from mcap.reader import make_reader

    from tests.logcheck import write_sample_log

    write_sample_log(tmp_path, n_frames=40)
    path = tmp_path / "run.mcap"
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    video = [c.id for c in summary.channels.values() if c.topic.endswith("/video")]
    data = bytearray(path.read_bytes())
    hit = 0
    for ci in summary.chunk_indexes:
        if set(video) & set(ci.message_index_offsets):
            assert set(ci.message_index_offsets) <= set(video) | {
                c.id for c in summary.channels.values() if c.topic.endswith("/image")}
            mid = ci.chunk_start_offset + ci.chunk_length // 2
            data[mid : mid + 16] = bytes(b ^ 0xFF for b in data[mid : mid + 16])
            hit += 1
    assert hit >= 1
    path.write_bytes(bytes(data))
    ep = read_episode(path, entities=["robot/joints", "scores", "events"])
    assert len(ep.channels["robot/joints"]) == 40 * 8
    assert len(read_episode(path).channels["world/cameras/view1/container/box"]) == 40
    with pytest.raises(LogReadError, match="corrupt"):
        read_episode(path, entities=["world/cameras/view1/video"])


def test_forgotten_close_still_writes_footers_at_exit(tmp_path: Path) -> None:
    """A script that never calls close() (no `with`) still leaves complete files."""
    script = textwrap.dedent("""
        import sys
        import numpy as np
        from replay import schema
        from replay.log import RunLog
        log = RunLog(sys.argv[1], recording_id="C1/forgot")
        for s in range(100):
            log.log(schema.ROBOT_JOINTS, np.full(6, float(s)), step=s)
    """)
    subprocess.run([sys.executable, "-c", script, str(tmp_path)], check=True, cwd=REPO,
                   timeout=60)  # fmt: skip
    verify_rrd(tmp_path / "run.rrd")
    check_mcap(tmp_path / "run.mcap", strict_order=True)
    for suffix in ("rrd", "mcap"):
        ep = read_episode(tmp_path / f"run.{suffix}")
        assert not ep.truncated and len(ep.channels["robot/joints"]) == 100


def test_rescore_of_a_truncated_log_says_what_its_scores_are_of(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``rescore --allow-truncated`` of the demo's golden log cut at 95 % (after the grasp,
    before the delivery is logged): the scores are of the logged part, what was not logged
    is not measured (NE), and the table, the JSON and a warning say so."""
    golden = Path(__file__).resolve().parents[2] / "recordings" / "golden" / "demo.mcap"
    data = golden.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) * 95 // 100])
    assert main(["rescore", str(cut)]) == 2
    assert "--allow-truncated" in capsys.readouterr().err
    assert main(["rescore", str(cut), "--allow-truncated"]) == 0
    out, err = capsys.readouterr()
    assert "cut.mcap (truncated)" in out and " NE " in out
    assert err.startswith(f"warning: {cut}: truncated log read with --allow-truncated")
    assert main(["rescore", str(golden), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["results"][0]["truncated"] is False
    assert main(["rescore", str(cut), "--allow-truncated", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["results"][0]["truncated"] is True
