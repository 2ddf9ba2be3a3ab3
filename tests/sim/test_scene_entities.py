"""The environment in the 3D view: the tables, the person's body and the jug.

The person's body boxes join the shoulders to the wrists the simulated hands are posed
from; the simulator's logs (the goldens) carry its tables and that body; the logged jug
mesh is the twin of the one the synthetic recordings are rendered with.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from replay import jug, schema
from replay.log import read_episode
from sim.hand_pose import open_pose
from sim.person_body import BODY_PARTS, SHOULDERS_M, TORSO_CENTRE_M, body_boxes
from sim.scene import DELIVERY_TABLE, HANDOVER_TABLE, TABLE_HEIGHT_M, table_boxes

GOLDEN = Path(__file__).resolve().parents[2] / "recordings" / "golden"


def _ends(row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two ends of a segment box: centre ∓ half length along its rotated z axis."""
    x, y, z, w = row[6:]
    axis = np.array([2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y)])
    return row[:3] - row[5] * axis, row[:3] + row[5] * axis


def _hands() -> np.ndarray:
    return np.stack([open_pose("left", np.array([-0.12, -0.30, 0.12])),
                     open_pose("right", np.array([0.15, -0.25, 0.20]))])  # fmt: skip


def test_arms_join_the_shoulders_to_the_wrists() -> None:
    hands = _hands()
    rows = body_boxes(hands)
    assert rows.shape == (len(BODY_PARTS), 10) and np.isfinite(rows).all()
    np.testing.assert_array_equal(rows[0, :3], TORSO_CENTRE_M)
    np.testing.assert_allclose(np.linalg.norm(rows[:, 6:], axis=1), 1.0)
    for i, side in enumerate(("left", "right")):
        s0, elbow = _ends(rows[2 + 2 * i])
        e0, wrist = _ends(rows[3 + 2 * i])
        np.testing.assert_allclose(s0, SHOULDERS_M[side], atol=1e-9)
        np.testing.assert_allclose(elbow, e0, atol=1e-9)
        np.testing.assert_allclose(wrist, hands[i, 0], atol=1e-9)
        assert elbow[2] < SHOULDERS_M[side][2]  # the elbow hangs below the shoulder


def test_an_unseen_hand_has_no_arm() -> None:
    hands = _hands()
    hands[1] = np.nan
    rows = body_boxes(hands)
    assert np.isfinite(rows[:4]).all() and np.isnan(rows[4:]).all()


def test_table_boxes_are_the_simulated_tables() -> None:
    rows = table_boxes()
    for row, ((cx, cy), (hx, hy)) in zip(rows, (HANDOVER_TABLE, DELIVERY_TABLE), strict=True):
        np.testing.assert_array_equal(row, [cx, cy, -TABLE_HEIGHT_M / 2, hx, hy,
                                            TABLE_HEIGHT_M / 2, 0, 0, 0, 1])  # fmt: skip
    assert (rows[:, 2] + rows[:, 5] == 0.0).all()  # the tops at z = 0: the board's plane


@pytest.mark.parametrize("name", ["demo", "scripted_low"])
def test_simulator_logs_the_tables_and_the_person(name: str) -> None:
    ep = read_episode(GOLDEN / f"{name}.mcap")
    np.testing.assert_array_equal(ep.require(schema.SIM_TABLES).values[0], table_boxes())
    person = ep.require(schema.SIM_PERSON)
    hands = [ep.require(schema.entity(schema.SIM_HAND_KEYPOINTS, side=s)) for s in schema.SIDES]
    assert len(person) > (1 if name == "demo" else 0)  # scripted hands hold still
    moved = set().union(*(h.frames.tolist() for h in hands))
    assert set(person.frames.tolist()) == moved  # logged when (and only when) a hand moved
    for frame, body in zip(person.frames.tolist(), person.values, strict=True):
        kp = np.stack([h.values[np.searchsorted(h.frames, frame, side="right") - 1]
                       for h in hands])  # the latest hand rows at that frame
        np.testing.assert_array_equal(body, body_boxes(kp))


def test_logged_jug_is_the_rendered_jug() -> None:
    trimesh = pytest.importorskip("trimesh")
    from sim.synth.scene import jug_mesh as rendered_jug

    rendered = rendered_jug()
    logged = jug.jug_mesh()
    assert isinstance(rendered, trimesh.Trimesh)
    np.testing.assert_allclose(np.asarray(logged.vertices_m).min(axis=0), rendered.bounds[0],
                               atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(np.asarray(logged.vertices_m).max(axis=0), rendered.bounds[1],
                               atol=1e-6)  # fmt: skip
    v, t = np.asarray(logged.vertices_m), np.asarray(logged.triangles)
    a, b, c = (v[t[:, k]] for k in range(3))
    volume = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0
    assert volume == pytest.approx(rendered.volume, rel=0.02)
