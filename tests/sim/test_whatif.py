"""What-if replay: ``resimulate`` and ``branch`` from a log alone (sim.whatif).

Acceptance of issue #14 on every golden log: the log re-simulates to itself, a branch
with no changes reproduces its parent, and a branch without safe grasp from an approach
frame K diverges first at K or later (never before).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from replay.compare import compare_episodes
from replay.errors import InputError
from replay.log import read_episode
from replay.sim_inputs import has_sim_inputs, inputs_from_episode
from sim.whatif import BranchChanges, branch, parse_set, resimulate
from tests.replay.handover_cases import REPO

GOLDEN = REPO / "recordings" / "golden"
NAMES = sorted(k for k in json.loads((GOLDEN / "goldens.json").read_text())
               if not k.startswith("_"))  # fmt: skip


def _approach_frame(path: Path) -> int:
    """A frame in the middle of the logged approach (the safe-region interval's rows)."""
    frames = read_episode(path).require("sim/safe_region/interval").frames
    return int(frames[len(frames) // 2])


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_golden_resimulates_and_branches(name: str, tmp_path: Path) -> None:
    golden = GOLDEN / f"{name}.mcap"
    parent = read_episode(golden)
    assert has_sim_inputs(parent)
    resimulate(golden, tmp_path / "re")
    again = compare_episodes(parent, read_episode(tmp_path / "re" / "run.mcap"))
    assert again.matched, again.first.line() if again.first else ""

    k = _approach_frame(golden)
    branch(golden, k, BranchChanges(), tmp_path / "same")
    same = compare_episodes(parent, read_episode(tmp_path / "same" / "run.mcap"))
    assert same.matched, same.first.line() if same.first else ""

    branch(golden, k, BranchChanges(safe_grasp=False), tmp_path / "nosg")
    child = read_episode(tmp_path / "nosg" / "run.mcap")
    diff = compare_episodes(parent, child)
    first = diff.first
    assert first is None or (first.frame is not None and first.frame >= k), first
    assert child.metadata["parent"]["at_frame"] == k
    assert child.metadata["parent"]["changes"] == {"safe_grasp": False}


def test_branch_moves_the_hands_from_k_only(tmp_path: Path) -> None:
    golden = GOLDEN / "scripted_low.mcap"
    k = 20
    branch(golden, k, BranchChanges(hand_offset_m=(0.0, 0.0, 0.05)), tmp_path / "b")
    child = inputs_from_episode(read_episode(tmp_path / "b" / "run.mcap")).estimates
    parent = inputs_from_episode(read_episode(golden)).estimates
    # the branch logs the inputs it ran on: identical before K, offset from K
    np.testing.assert_array_equal(child.hands_m[:k], parent.hands_m[:k])
    np.testing.assert_allclose(child.hands_m[k:], parent.hands_m[k:] + [0.0, 0.0, 0.05],
                               atol=1e-12)  # NaN (a hand never seen) stays NaN


def test_bad_branch_input_is_one_line(tmp_path: Path) -> None:
    golden = GOLDEN / "scripted_low.mcap"
    with pytest.raises(InputError, match="outside the run"):
        branch(golden, 10_000, BranchChanges(), tmp_path / "x")
    with pytest.raises(InputError, match="unknown parameter; use one of"):
        parse_set(["speed=3"])
    with pytest.raises(InputError, match=r"gain must be in \[0.01, 1\]"):
        parse_set(["gain=7"])
    assert parse_set(["gain=0.3", "close_steps=50"]) == (("gain", 0.3), ("close_steps", 50.0))
    exe = Path(sys.executable).with_name("handover")
    # a log without simulator inputs: the perception-side ground-truth log of a sample
    gt_log = REPO / "recordings" / "demo" / "C4" / "gt" / "s0_fi0_fu0_b0_l0.mcap"
    done = subprocess.run([str(exe), "resimulate", str(gt_log), "--out", str(tmp_path / "r")],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "no simulator inputs" in done.stderr
    done = subprocess.run([str(exe), "branch", str(golden), "--at-frame", "5", "--set", "x=1",
                           "--out", str(tmp_path / "b")], capture_output=True, text=True,
                          check=False)  # fmt: skip
    assert done.returncode == 2 and "unknown parameter" in done.stderr
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_oracle_branch_of_an_oracle_run_changes_nothing(tmp_path: Path) -> None:
    """The demo golden ran on oracle estimates: taking the oracle's trajectories from K on
    reproduces it; a recording of another length is refused in one line."""
    golden = GOLDEN / "demo.mcap"
    changes = BranchChanges(estimator="oracle", recording=str(REPO / "recordings" / "demo"))
    branch(golden, 150, changes, tmp_path / "o")
    same = compare_episodes(read_episode(golden), read_episode(tmp_path / "o" / "run.mcap"))
    assert same.matched, same.first.line() if same.first else ""
    other = BranchChanges(estimator="oracle", recording=str(REPO / "recordings" / "no_region"))
    with pytest.raises(InputError, match="give the run's own recording"):
        branch(golden, 150, other, tmp_path / "x")


def test_a_run_log_resimulates_too(tmp_path: Path) -> None:
    """``handover run`` logs the estimates and the simulation in one log; the simulator's own
    inputs in it (config included) are enough to simulate it again."""
    exe = Path(sys.executable).with_name("handover")
    done = subprocess.run([str(exe), "run", str(REPO / "recordings" / "demo"), "--estimator",
                           "oracle", "--out", str(tmp_path / "run"), "--no-progress"],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    log = tmp_path / "run" / "run.mcap"
    resimulate(log, tmp_path / "re")
    again = compare_episodes(read_episode(log), read_episode(tmp_path / "re" / "run.mcap"))
    assert again.matched, again.first.line() if again.first else ""
