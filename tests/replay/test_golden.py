"""Golden-log regression: re-run each golden's simulation and compare, entity by entity.

Each ``recordings/golden/<name>.mcap`` is a ``handover simulate`` run (oracle
estimates of a sample recording, or a scripted case — see
``recordings/golden/goldens.json``) reduced to its non-heavy entities. The
test re-runs the same command and fails when any number moves beyond the
per-unit tolerances of :mod:`replay.tolerances` (or a new entity, row or
shape appears), printing the first divergence.

How to update the goldens after an intended change::

    .venv/bin/python recordings/golden/regenerate.py            # all of them
    .venv/bin/python recordings/golden/regenerate.py demo       # or one
    .venv/bin/handover compare recordings/golden/demo.mcap <old copy>   # review what moved
    git add recordings/golden/*.mcap   # commit with the change that moved them, saying why

Never regenerate to silence an unexplained divergence: find what moved first
(``handover compare GOLDEN CANDIDATE`` names the entity, frame and values).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from replay.log import read_episode
from replay.testing import assert_matches_golden
from tests.replay.handover_cases import REPO

GOLDEN = REPO / "recordings" / "golden"
MANIFEST = {k: v for k, v in json.loads((GOLDEN / "goldens.json").read_text()).items()
            if not k.startswith("_")}


def _run(name: str, out: Path) -> Path:
    import subprocess
    import sys

    spec = MANIFEST[name]
    recording = str(spec["recording"])
    if not recording.startswith("scripted:"):
        recording = str(REPO / recording)
    exe = Path(sys.executable).with_name("handover")
    cmd = [str(exe), "simulate", recording, *spec["args"], "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900, check=False)
    assert done.returncode == 0, f"{' '.join(cmd)}: {done.stderr[-2000:]}"
    return out


def test_every_golden_is_listed_small_and_readable():
    assert set(MANIFEST) == {p.stem for p in GOLDEN.glob("*.mcap")}
    for name in MANIFEST:
        path = GOLDEN / f"{name}.mcap"
        assert path.stat().st_size < 3_000_000, f"{path} is too big for a golden"
        ep = read_episode(path)
        assert ep.channels and "scores" in ep.channels
        assert not any(ch.entity.kind.value in ("video", "image") for ch in ep.channels.values())


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_rerun_matches_golden(name, tmp_path):
    out = _run(name, tmp_path)
    assert_matches_golden(out / "run.mcap", GOLDEN / f"{name}.mcap")
    if name == "scripted_low":  # and across formats: the .rrd of the re-run, too
        assert_matches_golden(out / "run.rrd", GOLDEN / f"{name}.mcap")


@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_golden_rescores_to_its_live_scores_and_diagnoses_its_outcome(name):
    """Real simulator logs: rescore with defaults == the logged SCORES, exactly; the
    diagnosis names the outcome's failure (NE, tip-over, drop, miss) when there is one."""
    from replay.diagnose import diagnose
    from replay.rescore import rescore_file

    path = GOLDEN / f"{name}.mcap"
    result = rescore_file(path)
    assert result.matches_live, (result.scores, result.live)
    kinds = {f.kind for f in diagnose(read_episode(path))}
    expected = {"not_executed": "not_executed", "tipped_over": "tip_over", "dropped": "drop",
                "missed": "missed_delivery"}.get(result.outcome or "")
    if expected is not None:
        assert expected in kinds, (result.outcome, kinds)
    if result.outcome == "delivered":
        assert not kinds & {"not_executed", "tip_over", "drop", "missed_delivery"}, kinds


# Physically plausible contact forces (N): a held container of at most ~0.5 kg needs tens of
# newtons of grip; nothing of the robot may press on a table; touching a hand at all is a
# failure the run must not contain; the per-link forces add up to the totals.
MAX_CONTAINER_N = 100.0
MAX_TABLE_N = 5.0  # replay.thresholds: robot_contact_n
MAX_HAND_N = 1.0  # replay.thresholds: hand_collision_n


@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_golden_contact_forces_are_physically_plausible(name):
    """No robot link presses on a table or a hand in any golden (the demo used to press on
    the delivery table with 1.27 kN), no robot_collision finding, and the per-link forces
    of ``sim/robot_contact_forces`` add up to ``sim/contact_forces``."""
    import numpy as np

    from replay import schema
    from replay.diagnose import detect_robot_collision

    ep = read_episode(GOLDEN / f"{name}.mcap")
    forces = ep.channels.get(schema.CONTACT_FORCES.path)
    if forces is None:  # not executed before any contact was measured
        return
    v = np.asarray(forces.values, dtype=np.float64)
    assert np.isfinite(v).all() and (v >= 0).all()
    assert v[:, 0].max() <= MAX_CONTAINER_N, v[:, 0].max()
    assert v[:, 3].max() <= MAX_TABLE_N, (v[:, 3].max(), int(forces.frames[v[:, 3].argmax()]))
    assert v[:, 1:3].max() <= MAX_HAND_N, v[:, 1:3].max()
    assert detect_robot_collision(ep) == []
    links = ep.require(schema.ROBOT_LINK_CONTACT_FORCES, "per-link contact forces")
    per_link = np.stack([np.asarray(r, np.float64) for r in links.values])
    n = per_link.shape[1] // 2
    assert links.times_ns.tolist() == forces.times_ns.tolist()
    np.testing.assert_allclose(per_link[:, :n].sum(axis=1), v[:, 3], atol=1e-6)
    np.testing.assert_allclose(per_link[:, n:].sum(axis=1), v[:, 1] + v[:, 2], atol=1e-6)
