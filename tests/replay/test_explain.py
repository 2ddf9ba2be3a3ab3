"""``diagnose --explain``: a what-if branch that avoids a diagnosed failure (replay.explain)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


def test_explain_finds_the_grip_that_avoids_a_drop(tmp_path: Path) -> None:
    """The scripted small-effort case drops the cup; a branch at its grasp with the full
    effort delivers it, and --explain says so (a tighter width alone does not)."""
    exe = Path(sys.executable).with_name("handover")
    run = tmp_path / "se"
    done = subprocess.run([str(exe), "simulate", "scripted:small_effort", "--estimates",
                           "scripted", "--out", str(run)], capture_output=True, text=True,
                          check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    done = subprocess.run([str(exe), "diagnose", str(run / "run.mcap"), "--json",
                           "--explain", str(tmp_path / "wi")], capture_output=True, text=True,
                          check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    (result,) = json.loads(done.stdout)["results"]
    drops = [e for e in result["explanations"] if e["kind"] == "drop"]
    by_change = {e["change"]: e for e in drops}
    assert by_change["--set effort_override=1.25"]["avoided"] is True
    assert by_change["--set effort_override=1.25"]["outcome"] == "delivered"
    assert by_change["--set tighter_m=0.02"]["avoided"] is False
    assert Path(by_change["--set effort_override=1.25"]["branch_log"]).is_file()
