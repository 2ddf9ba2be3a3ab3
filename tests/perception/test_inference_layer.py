"""Inference never imports the simulator: ``handover perceive`` with sim, pybullet,
coacd and pipeline made unimportable still writes its estimates and logs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from replay.dataset import RecordingPaths
from replay.estimates import Estimates

# A meta-path finder that refuses the simulator's layer before anything is imported,
# then the real ``handover`` dispatcher.
BLOCKED_RUN = """
import importlib.abc, sys
BLOCKED = {"sim", "pybullet", "pybullet_data", "coacd", "pipeline"}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ImportError(f"blocked by the test: {name}")
        return None
sys.meta_path.insert(0, Block())
try:
    import pybullet  # noqa: F401
except ImportError:
    pass
else:
    sys.exit("the import block does not work")
from replay.cli import main
code = main(sys.argv[1:])
leaked = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
sys.exit(code if not leaked else f"imported {leaked}")
"""


def test_perceive_runs_with_the_simulator_blocked(
    tiny_recording: RecordingPaths, tmp_path: Path
) -> None:
    out = tmp_path / "perceive"
    done = subprocess.run(
        [sys.executable, "-c", BLOCKED_RUN, "perceive", str(tiny_recording.root),
         "--out", str(out), "--masks", "gt", "--hands", "none", "--no-progress"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    est = Estimates.load(out / "estimates.npz")
    assert est.recording_id == tiny_recording.recording_id and est.source == "vision"
    assert (out / "perception.mcap").stat().st_size > 0


def test_the_block_refuses_a_verb_that_needs_the_simulator(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-c", BLOCKED_RUN, "simulate", "scripted:low", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode != 0 and "blocked by the test" in done.stderr
