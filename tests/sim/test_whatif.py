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

from replay import schema
from replay.carry import is_sim_event, is_sim_output
from replay.compare import Comparison, compare_episodes
from replay.dataset import RecordingPaths
from replay.errors import InputError
from replay.log import read_episode
from replay.log_contents import Episode
from replay.sim_inputs import has_sim_inputs, inputs_from_episode
from replay.tolerances import UNITS, Tolerance, Tolerances
from sim.whatif import BranchChanges, branch, parse_set, resimulate
from tests.perception.conftest import tiny_recording  # noqa: F401
from tests.replay.handover_cases import REPO

GOLDEN = REPO / "recordings" / "golden"
NAMES = sorted(k for k in json.loads((GOLDEN / "goldens.json").read_text())
               if not k.startswith("_"))  # fmt: skip


EXACT = Tolerances(units={u: Tolerance(0.0, 0.0) for u in UNITS})
"""Zero tolerances: every number bit for bit (NaN matches NaN)."""


def _grasp_frame(ep: Episode) -> int:
    ch = ep.require(schema.PHASE)
    return int(next(f for f, v in zip(ch.frames, ch.values, strict=True) if v == "grasp"))


def _why(diff: Comparison) -> str:
    return diff.first.line() if diff.first else ""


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
    resimulate(golden, tmp_path / "re")  # bit for bit: the simulator is deterministic
    again = compare_episodes(parent, read_episode(tmp_path / "re" / "run.mcap"), EXACT)
    assert again.matched, _why(again)

    k = _approach_frame(golden)
    branch(golden, k, BranchChanges(), tmp_path / "same")
    same = compare_episodes(parent, read_episode(tmp_path / "same" / "run.mcap"), EXACT)
    assert same.matched, _why(same)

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


def test_carried_prefix_is_the_prefix_run_again(tmp_path: Path,
                                                capfd: pytest.CaptureFixture[str]) -> None:
    """A branch re-runs its prefix without logging and carries the parent's rows instead:
    bit for bit the log of a branch that re-ran and logged the prefix, in both formats."""
    golden = GOLDEN / "demo.mcap"
    parent = read_episode(golden)
    k = _grasp_frame(parent)
    changes = BranchChanges(parameters=(("gain", 0.4),))
    branch(golden, k, changes, tmp_path / "fast")
    assert "does not replay" not in capfd.readouterr().err  # the prefix was carried
    branch(golden, k, changes, tmp_path / "full", log_prefix=True)
    full = read_episode(tmp_path / "full" / "run.mcap")
    for name in ("run.mcap", "run.rrd"):
        fast = read_episode(tmp_path / "fast" / name)
        same = compare_episodes(full, fast, EXACT)
        assert same.matched, f"{name}: {_why(same)}"
    diff = compare_episodes(parent, full)
    assert diff.first is not None and diff.first.frame is not None and diff.first.frame >= k
    # no change: the branch is its parent, bit for bit (also from its .rrd)
    branch(golden, k, BranchChanges(), tmp_path / "same")
    for name in ("run.mcap", "run.rrd"):
        same = compare_episodes(parent, read_episode(tmp_path / "same" / name), EXACT)
        assert same.matched, f"{name}: {_why(same)}"


def test_every_golden_event_is_the_simulators() -> None:
    """The goldens are simulator logs: every event in them is classified as the simulator's
    (so a branch carries exactly its prefix's events), every entity as its output."""
    for name in NAMES:
        ep = read_episode(GOLDEN / f"{name}.mcap")
        assert all(is_sim_event(ev) for ev in ep.require(schema.EVENTS).values), name
        assert all(is_sim_output(p) for p in ep.channels), name


@pytest.fixture(scope="module")
def run_log(tiny_recording: RecordingPaths, tmp_path_factory: pytest.TempPathFactory  # noqa: F811
            ) -> Path:  # fmt: skip
    """``handover run`` of the tiny recording: perception (the vision baseline, true masks)
    and the simulation in one log."""
    out = tmp_path_factory.mktemp("run")
    exe = Path(sys.executable).with_name("handover")
    done = subprocess.run([str(exe), "run", str(tiny_recording.root), "--out", str(out),
                           "--masks", "gt", "--no-progress"],
                          capture_output=True, text=True, check=False, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    return out / "run.mcap"


def test_branch_of_a_run_log_carries_perception(run_log: Path, tmp_path: Path) -> None:
    """A branch and a re-simulation of a ``handover run`` log keep its perception and
    recording entities and events: compare sees only the simulation's divergence."""
    parent = read_episode(run_log, include_heavy=True)
    own = {p for p in parent.channels if not is_sim_output(p)}
    assert schema.CONTAINER_CENTROID.path in own  # perception is in the parent
    perceived = [ev for ev in parent.require(schema.EVENTS).values if not is_sim_event(ev)]
    assert perceived  # and some of its events are perception's
    resimulate(run_log, tmp_path / "re")
    again = read_episode(tmp_path / "re" / "run.mcap", include_heavy=True)
    assert own <= set(again.channels)
    diff = compare_episodes(parent, again)
    assert diff.matched, _why(diff)
    k = _approach_frame(run_log)
    branch(run_log, k, BranchChanges(), tmp_path / "same")
    same = compare_episodes(parent, read_episode(tmp_path / "same" / "run.mcap",
                                                 include_heavy=True))  # fmt: skip
    assert same.matched, _why(same)
    branch(run_log, k, BranchChanges(parameters=(("gain", 0.2),)), tmp_path / "slow")
    slow = read_episode(tmp_path / "slow" / "run.mcap", include_heavy=True)
    assert own <= set(slow.channels)
    diff = compare_episodes(parent, slow)
    assert not diff.matched  # the slower approach changes the run ...
    assert all(d.frame is not None and d.frame >= k for d in diff.divergences), _why(diff)
    assert not any(d.entity in own for d in diff.divergences)  # ... never the perception


def test_a_branch_log_holds_its_own_change(tmp_path: Path,
                                           capfd: pytest.CaptureFixture[str]) -> None:
    """A branch logs where its configuration changed (SIM_INPUT_CONFIG_CHANGE rows), so the
    branch re-simulates to itself from its log alone, and a branch of it replays its prefix
    (the parent's change included) bit for bit and carries it."""
    golden = GOLDEN / "scripted_low.mcap"
    branch(golden, 10, BranchChanges(parameters=(("gain", 0.2),)), tmp_path / "b1")
    parent = tmp_path / "b1" / "run.mcap"
    inputs = inputs_from_episode(read_episode(parent))
    assert [k for k, _ in inputs.config_changes] == [10]
    assert inputs.config_at(9)["gain"] != 0.2 and inputs.config_at(10)["gain"] == 0.2
    resimulate(parent, tmp_path / "again")
    again = compare_episodes(read_episode(parent), read_episode(tmp_path / "again" / "run.mcap"),
                             EXACT)  # fmt: skip
    assert again.matched, _why(again)
    changes = BranchChanges(safe_grasp=False)
    branch(parent, 30, changes, tmp_path / "b2")
    assert "does not replay bit for bit" not in capfd.readouterr().err  # carried, not re-run
    branch(parent, 30, changes, tmp_path / "ref", log_prefix=True)
    b2 = read_episode(tmp_path / "b2" / "run.mcap")
    same = compare_episodes(read_episode(tmp_path / "ref" / "run.mcap"), b2, EXACT)
    assert same.matched, _why(same)
    both = inputs_from_episode(b2)
    assert [k for k, _ in both.config_changes] == [10, 30]
    assert both.config_at(30)["gain"] == 0.2 and both.config_at(30)["safe_grasp"] is False


def test_a_branch_before_its_parents_change_keeps_it_after(tmp_path: Path) -> None:
    """Branching a branch before the frame its parent changed at: this branch's change holds
    from its own K, and the parent's later change still comes, with this one on top."""
    golden = GOLDEN / "scripted_low.mcap"
    branch(golden, 40, BranchChanges(parameters=(("gain", 0.2),)), tmp_path / "b1")
    branch(tmp_path / "b1" / "run.mcap", 20, BranchChanges(safe_grasp=False), tmp_path / "b2")
    inputs = inputs_from_episode(read_episode(tmp_path / "b2" / "run.mcap"))
    assert [k for k, _ in inputs.config_changes] == [20, 40]
    assert inputs.config_at(20)["safe_grasp"] is False and inputs.config_at(20)["gain"] != 0.2
    assert inputs.config_at(40)["safe_grasp"] is False and inputs.config_at(40)["gain"] == 0.2
