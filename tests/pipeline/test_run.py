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


def test_a_run_that_cannot_reach_the_handover_is_refused_before_any_file(
        tmp_path: Path) -> None:  # fmt: skip
    """The demo's handover starts at frame 152 (its annotation): ``--max-frames 50`` would
    perceive none of it and score a "perfect" NE; it is one line, exit 2, nothing written."""
    demo = Path(__file__).resolve().parents[2] / "recordings" / "demo"
    out = subprocess.run([HANDOVER, "run", str(demo), "--out", str(tmp_path / "r"),
                          "--max-frames", "50", "--no-progress"],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert "the handover starts at frame 152" in out.stderr
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())
