"""evaluate over a dataset root: metrics against ground truth, JSON/CSV/PNG outputs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from perception.perceive import PerceptionConfig
from pipeline.evaluate import evaluate_root, find_recordings
from replay.dataset import RecordingPaths
from replay.errors import InputError


def test_evaluate_tiny_root(tiny_recording: RecordingPaths, tmp_path: Path,
                            capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    doc = evaluate_root(tiny_recording.root, tmp_path, PerceptionConfig(masks="gt"),
                        progress=False)  # fmt: skip
    s = doc["summary"]
    assert s["n_recordings"] == 1
    assert s["centroid_raw_error_mm"] < 5.0
    assert s["width_error_pct"] < 10.0 and s["height_error_pct"] < 10.0
    assert math.isnan(s["hand_error_mm"])  # the tiny recording has no hands
    saved = json.loads((tmp_path / "evaluation.json").read_text())
    assert saved["recordings"][0]["recording_id"] == "C1/s0_fi3_fu2_b0_l0"
    assert (tmp_path / "evaluation.csv").read_text().startswith("recording_id,")
    assert (tmp_path / "evaluation.png").read_bytes()[:4] == b"\x89PNG"
    assert "median over 1" in capsys.readouterr().out


def test_find_recordings_in_a_folder_of_roots(tiny_recording: RecordingPaths,
                                              tmp_path: Path) -> None:  # fmt: skip
    assert len(find_recordings(tiny_recording.root.parent)) >= 1
    with pytest.raises(InputError, match="no recordings"):
        find_recordings(tmp_path)
