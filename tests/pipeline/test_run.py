"""``handover run``: perception then simulation of one recording into one log."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from replay import schema
from replay.dataset import RecordingPaths
from replay.log import read_episode

HANDOVER = Path(sys.executable).with_name("handover")


@pytest.mark.slow
def test_run_command_perceives_and_simulates(
    tiny_recording: RecordingPaths, tmp_path: Path
) -> None:
    out = subprocess.run([HANDOVER, "run", str(tiny_recording.root), "--out", str(tmp_path),
                          "--masks", "gt", "--no-progress"],
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr
    doc = json.loads((tmp_path / "scores.json").read_text())
    assert doc["outcome"] in schema.OUTCOMES and set(doc["scores"]) >= {"human_safety_1"}
    ep = read_episode(tmp_path / "run.mcap")
    assert schema.CONTAINER_CENTROID.path in ep.channels  # perception ...
    assert schema.OUTCOME.path in ep.channels  # ... and simulation in one log
