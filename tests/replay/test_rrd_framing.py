"""The one place that knows the ``.rrd`` byte layout (:mod:`replay.log.rrd_framing`) fails
loudly when rerun-sdk changes, and recovers every killed writer's complete prefix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from replay import schema
from replay.errors import LogReadError
from replay.log import RunLog, read_episode, rrd_framing
from replay.log.keys import RRD_MAGIC


def test_installed_rerun_is_the_verified_one() -> None:
    found = rrd_framing.installed_rerun()
    assert found == rrd_framing.VERIFIED_FOR, (
        f"rerun-sdk {found} is installed but replay/log/rrd_framing.py knows the .rrd layout "
        f"of {rrd_framing.VERIFIED_FOR}: re-check the layout in its docstring against the new "
        "version (this file's other tests), then update VERIFIED_FOR")


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("framing")
    with RunLog(out, recording_id="C1/framing", seed=0, formats=("rrd",)) as log:
        for f in range(30):
            log.log(schema.FILLING_DECISION, "empty", frame=f)
            for s in range(f * 8, f * 8 + 8):
                log.log(schema.ROBOT_JOINTS, np.full(6, float(s)), step=s)
            log.flush()  # one chunk a frame: many messages to cut between
    return out / "run.rrd"


def test_layout_of_a_complete_file(rrd: Path) -> None:
    data = rrd.read_bytes()
    assert data.startswith(RRD_MAGIC)
    assert rrd_framing.complete_prefix(rrd) == (len(data) - rrd_framing.TRAILER_BYTES, True)
    assert data[-12:-4] == rrd_framing.TRAILER_MAGIC


def test_every_cut_reads_its_complete_prefix(rrd: Path, tmp_path: Path) -> None:
    data = rrd.read_bytes()
    cut = tmp_path / "cut.rrd"
    counts = []
    for n in [*np.linspace(len(data) // 20, len(data) - 1, 40).astype(int).tolist(),
              len(data) - rrd_framing.TRAILER_BYTES]:  # fmt: skip
        cut.write_bytes(data[:n])
        with pytest.raises(LogReadError, match="truncated"):
            read_episode(cut)
        try:
            ep = read_episode(cut, allow_truncated=True)
        except LogReadError as exc:  # only before the run metadata is complete
            assert "no complete run metadata" in str(exc), str(exc)
            counts.append(0)
            continue
        channel = ep.get("robot/joints")  # absent until its descriptor was written
        joints = channel.values if channel is not None else np.zeros((0, 6))
        assert ep.truncated and np.array_equal(joints[:, 0], np.arange(len(joints)))
        counts.append(len(joints))
    assert counts == sorted(counts) and counts[-1] == 30 * 8 and len(set(counts)) > 10


def test_corrupt_framing_names_a_changed_rerun(
    rrd: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = bytearray(rrd.read_bytes()[: rrd.stat().st_size // 2])
    data[12:20] = b"\xff" * 8
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(bytes(data))
    with pytest.raises(LogReadError, match=r"corrupt \.rrd \(bad message header at byte 12\)$"):
        read_episode(bad, allow_truncated=True)
    monkeypatch.setattr(rrd_framing, "installed_rerun", lambda: "0.99.0")
    with pytest.raises(LogReadError, match=r"rerun-sdk 0\.99\.0 is installed .* 0\.41\.0"):
        read_episode(bad, allow_truncated=True)
