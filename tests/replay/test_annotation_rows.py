"""An annotation row a run would misread is refused in one line, naming the file and row."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from replay.dataset import annotation_for, resolve_recording
from replay.errors import InputError

DEMO = Path(__file__).resolve().parents[2] / "recordings" / "demo"
STEM = "C4/s0_fi0_fu0_b0_l0"


def _with_row(tmp_path: Path, old: str, new: str) -> Path:
    root = tmp_path / "demo"
    shutil.copytree(DEMO, root)
    csv = root / "annotations.csv"
    text = csv.read_text()
    assert old in text
    csv.write_text(text.replace(old, new, 1))
    return root


@pytest.mark.parametrize(("old", "new", "says"), [
    (",152,", ",999,", "handover_start_frame 999 is past its 210 frames (0-209)"),
    (",152,", ",abc,", "handover_start_frame 'abc' is not a frame number"),
    (",152,", ",-5,", "handover_start_frame -5 is not a frame number"),
    (",640,360,clear_region\n", "\n", "has no width_px, height_px, case"),
])  # fmt: skip
def test_a_row_a_run_would_misread_is_one_line(tmp_path: Path, old: str, new: str,
                                               says: str) -> None:
    root = _with_row(tmp_path, old, new)
    with pytest.raises(InputError, match=f"annotations.csv: .*{re.escape(says)}") as exc:
        annotation_for(resolve_recording(root / STEM))
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("start", ["-1", ""])
def test_a_start_frame_not_annotated_is_read_as_such(tmp_path: Path, start: str) -> None:
    root = _with_row(tmp_path, ",152,", f",{start},")
    row = annotation_for(resolve_recording(root / STEM))
    assert row is not None and row["handover_start_frame"] in (-1, "")
    assert annotation_for(resolve_recording(DEMO / STEM))["handover_start_frame"] == 152
