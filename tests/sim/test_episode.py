"""Acceptance of issue #3 on the scripted cases (exact estimates), with real PyBullet.

Fewer solver iterations than the reference (30 vs 150) keep the suite fast; the
behaviour tested (where the robot grasps, whether it holds) does not depend on it.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from replay import schema
from replay.diagnose import diagnose
from replay.episode_scores import scores_from_measurements
from replay.log import RunLog, read_episode
from replay.rescore import rescore_file
from sim.episode import EpisodeConfig, EpisodeResult, run_episode
from sim.scripted import scripted_case

ITERATIONS = 30


def simulate(
    name: str, tmp_path: Path, safe: bool = True, formats: tuple[str, ...] = (), **kw: object
) -> EpisodeResult:
    case = scripted_case(name)
    est = kw.pop("estimates", case.estimates)
    cfg = EpisodeConfig(
        safe_grasp=safe, solver_iterations=ITERATIONS, effort_override=case.effort_override,
        cache_dir=tmp_path / "cache", **kw,  # type: ignore[arg-type]
    )  # fmt: skip
    with RunLog(tmp_path / "out", recording_id=case.estimates.recording_id, formats=formats) as log:
        return run_episode(est, case.true_mass_kg, cfg, log)  # type: ignore[arg-type]


def test_hand_low_region_above_grasped_held_delivered(tmp_path: Path) -> None:
    r = simulate("low", tmp_path, formats=("mcap",))
    assert r.outcome == "delivered"
    assert "grasp" in r.events and "slip" not in r.events and "drop" not in r.events
    assert r.scores["delivery_1"] >= 0.8
    assert r.scores["human_safety_1"] >= 0.9
    ep = read_episode(tmp_path / "out" / "run.mcap")
    # the robot grasped above the hand: the chosen region lies above every hand keypoint
    interval = ep.require(schema.SAFE_REGION_INTERVAL).values
    hand = scripted_case("low").estimates.hands_m[0, 1]
    assert np.nanmin(interval[:, 0]) > hand[:, 2].max()
    assert np.all(ep.require(schema.CONTACT_FORCES).values[:, 1:3] == 0.0)  # never touched a hand
    # live scores are reproduced from the logged raw measurements
    logged = ep.require(schema.SCORES).values[-1]
    np.testing.assert_array_equal(logged, scores_from_measurements(r.measurements).as_array())
    assert str(ep.require(schema.OUTCOME).values[-1]) == "delivered"
    phases = [str(v) for v in ep.require(schema.PHASE).values]
    assert phases == list(schema.PHASES)


def test_hand_over_middle_baseline_touches_safe_does_not(tmp_path: Path) -> None:
    base = simulate("middle", tmp_path / "base", safe=False)
    assert base.scores["human_safety_1"] < 0.5
    assert "hand_contact" in base.events
    safe = simulate("middle", tmp_path / "safe", safe=True)
    assert "hand_contact" not in safe.events
    assert safe.measurements.min_hand_distance_m > 0.0


def test_hand_covering_the_cup_not_executed(tmp_path: Path) -> None:
    r = simulate("covering", tmp_path)
    assert r.outcome == "not_executed"
    assert "no_safe_region" in r.events and "grasp" not in r.events
    assert r.scores["human_safety_1"] == pytest.approx(1.0, abs=1e-3)
    assert np.isnan(r.scores["delivery_1"])


def test_too_small_effort_slips_or_drops(tmp_path: Path) -> None:
    r = simulate("small_effort", tmp_path)
    assert {"slip", "drop"} & set(r.events)
    assert r.outcome in ("dropped", "tipped_over", "missed")
    assert r.scores["object_safety_measured_1"] < 0.2


def test_same_inputs_and_seed_give_identical_logged_numbers(tmp_path: Path) -> None:
    eps = []
    for k in range(2):
        simulate("low", tmp_path / str(k), formats=("mcap",), seed=3)
        eps.append(read_episode(tmp_path / str(k) / "out" / "run.mcap"))
    a, b = eps
    assert sorted(a.channels) == sorted(b.channels)
    compared = 0
    for path, ch in a.channels.items():
        other = b.channels[path]
        np.testing.assert_array_equal(ch.times_ns, other.times_ns, err_msg=path)
        if isinstance(ch.values, np.ndarray):
            np.testing.assert_array_equal(ch.values, other.values, err_msg=path)
            compared += 1
    assert compared >= 10


def _with(est: object, **changes: object) -> object:
    return dataclasses.replace(est, **changes)  # type: ignore[call-overload]


def test_nan_poses_and_missing_frames_hold_the_last_valid_pose(tmp_path: Path) -> None:
    est = scripted_case("low").estimates
    centroid = est.centroid_m.copy()
    centroid[5:15] = np.nan  # lost container
    hands = est.hands_m.copy()
    hands[20:30] = np.nan  # lost hand
    r = simulate("low", tmp_path, estimates=_with(est, centroid_m=centroid, hands_m=hands))
    assert r.outcome in schema.OUTCOMES
    assert r.outcome == "delivered"


@pytest.mark.parametrize(
    ("change", "outcome"),
    [
        ("all_nan", "invalid_estimates"),
        ("empty_shape", "invalid_estimates"),
        ("no_frames", "invalid_estimates"),
        ("unreachable", "unreachable"),
    ],
)
def test_bad_estimates_end_in_a_named_outcome(tmp_path: Path, change: str, outcome: str) -> None:
    est = scripted_case("low").estimates
    if change == "all_nan":
        bad = _with(est, centroid_m=np.full_like(est.centroid_m, np.nan))
    elif change == "empty_shape":
        bad = _with(est, shape_points_m=np.zeros((0, 3)), width_profile_m=np.zeros((0, 2)))
    elif change == "no_frames":
        bad = dataclasses.replace(
            est, **{f: getattr(est, f)[:0] for f in (
                "centroid_m", "centroid_raw_m", "orientation_xyzw", "hands_m", "hands_raw_m",
                "boxes_px", "filling_probs")},
        )  # fmt: skip
    else:
        far = est.centroid_m + [0.0, -3.0, 0.0]
        bad = _with(est, centroid_m=far, hands_m=est.hands_m + [0.0, -3.0, 0.0])
    r = simulate("low", tmp_path, formats=("mcap",), estimates=bad)
    assert r.outcome == outcome
    ep = read_episode(tmp_path / "out" / "run.mcap")
    assert str(ep.require(schema.OUTCOME).values[-1]) == outcome
    names = [e.name for e in ep.require(schema.EVENTS).values]
    assert "outcome" in names
    # the log of a refused or held-back run still re-scores (NE) and diagnoses
    again = rescore_file(tmp_path / "out" / "run.mcap")
    assert again.outcome == outcome and again.matches_live
    assert math.isnan(again.scores.delivery_1)
    assert math.isnan(again.scores.human_safety_1) == (outcome == "invalid_estimates")
    kinds = {f.kind for f in diagnose(read_episode(tmp_path / "out" / "run.mcap"))}
    assert "not_executed" in kinds


def test_target_switch_between_disjoint_regions_is_an_event(tmp_path: Path) -> None:
    """The hand moves from below the middle to above it: the larger part flips from the upper
    to the lower one and the target jumps (the robot is told to wait, so it never grasps)."""
    from sim.hand_pose import grip_pose
    from sim.scripted import CUP_CENTROID_M

    est = scripted_case("middle", n_frames=20).estimates
    hands = est.hands_m.copy()
    t = np.asarray(CUP_CENTROID_M)
    for f in range(20):
        dz = -0.006 if f < 10 else 0.006
        hands[f, 1] = grip_pose("right", t[:2], 0.031, t[2] + dz, spread=0.8)
    r = simulate("middle", tmp_path, estimates=_with(est, hands_m=hands), start_frame=10**6,
                 hold_after_end_s=0.2)  # fmt: skip
    assert "target_switch" in r.events
    assert r.outcome == "not_executed"


SAMPLES = Path(__file__).resolve().parents[2] / "recordings"


@pytest.mark.skipif(not (SAMPLES / "clear_region").exists(), reason="sample recordings absent")
def test_sample_recording_wine_glass_from_oracle_estimates(tmp_path: Path) -> None:
    """A synthetic recording (C5 wine glass: concave, decomposed with CoACD) end to end."""
    from sim.commands import resolve_inputs

    target, estimates = resolve_inputs(str(SAMPLES / "clear_region"), "oracle")
    cfg = EpisodeConfig(solver_iterations=ITERATIONS, start_frame=target.start_frame,
                        cache_dir=tmp_path / "cache")  # fmt: skip
    with RunLog(tmp_path, recording_id=target.recording_id, formats=()) as log:
        r = run_episode(estimates, target.true_mass_kg, cfg, log)
    assert list((tmp_path / "cache").rglob("*.obj"))  # the glass was decomposed into hulls
    assert r.outcome == "delivered"
    assert r.scores["human_safety_1"] >= 0.9 and r.scores["delivery_1"] >= 0.8


def test_rescore_from_the_log_reproduces_the_live_scores(tmp_path: Path) -> None:
    """`handover rescore` reads the raw measurements back and calls the same scoring function."""
    from replay.rescore import measurements_from_episode

    for name, safe in (("low", True), ("middle", False), ("covering", True)):
        r = simulate(name, tmp_path / f"{name}{safe}", safe=safe, formats=("rrd", "mcap"))
        for ext in ("mcap", "rrd"):
            ep = read_episode(tmp_path / f"{name}{safe}" / "out" / f"run.{ext}")
            m = measurements_from_episode(ep)
            np.testing.assert_array_equal(
                scores_from_measurements(m).as_array(),
                ep.require(schema.SCORES).values[-1], err_msg=f"{name} {ext}",
            )  # fmt: skip
            assert m.executed == r.measurements.executed


def test_an_arm_that_cannot_follow_its_path_is_logged_once_per_streak(tmp_path: Path) -> None:
    """IK residuals above 1 cm for 5 frames give one ``ik_residual`` warning (with the
    residual); a good frame ends the streak; the worst residual is kept, and a streak on the
    way to a grasp goal becomes the NE reason."""
    from sim.episode import IK_STREAK_FRAMES, _watch_ik
    from sim.episode_log import FrameLogger
    from sim.episode_state import State

    st = State()
    with RunLog(tmp_path, formats=("mcap",)) as log:
        flog = FrameLogger.__new__(FrameLogger)
        flog.log = log
        for frame, r in enumerate([0.02] * 8 + [0.001] + [0.03] * IK_STREAK_FRAMES):
            st.step = 8 * frame
            if frame == 9:
                st.goal_m = np.zeros(3)  # the second streak is on the way to a grasp
            _watch_ik(st, flog, r)
    assert st.events == ["ik_residual", "ik_residual"] and st.ik_worst_m == 0.03
    assert st.ik_blocked_grasp
    ep = read_episode(tmp_path / "run.mcap")
    ch = ep.channels["events"]
    rows = [(int(f), e) for f, e in zip(ch.frames, ch.values, strict=True)
            if e.name == "ik_residual"]  # fmt: skip
    assert [f for f, _ in rows] == [IK_STREAK_FRAMES - 1, 8 + IK_STREAK_FRAMES]
    assert rows[0][1].level == "warn" and rows[0][1].detail["residual_m"] == 0.02
    assert [e.detail["toward_grasp"] for _, e in rows] == [False, True]


def _tilted_about_x(est: object, deg: float) -> object:
    """The estimates with the container held tilted by ``deg`` about the pads' closing axis."""
    a = np.radians(deg)
    q = np.array([np.sin(a / 2), 0.0, 0.0, np.cos(a / 2)])
    return _with(est, orientation_xyzw=np.tile(q, (est.n_frames, 1)))  # type: ignore[attr-defined]


def test_a_cup_held_tilted_is_turned_upright_and_set_down_on_the_table(tmp_path: Path) -> None:
    """Held 30° from upright, its top towards the robot (beyond the cup's 25° tip angle) and
    grasped that way: the tool turns it back on the way and sets it down — its lowest point
    on the table top when the pads open, not above it — and it stands within the paper's
    accuracy (it used to be let go as held, 5 mm above the table, and fell over)."""
    import pybullet as pb

    est = _tilted_about_x(scripted_case("low").estimates, -30.0)
    r = simulate("low", tmp_path, formats=("mcap",), estimates=est)
    assert r.outcome == "delivered", r.events
    assert r.measurements.delivery_tilt_rad < 0.05
    assert r.scores["delivery_1"] >= 0.9
    ep = read_episode(tmp_path / "out" / "run.mcap")
    phase = ep.require(schema.PHASE)
    t_release = int(phase.times_ns[[str(v) for v in phase.values].index("release")])
    pose = ep.require(schema.SIM_CONTAINER_POSE)
    row = pose.stacked()[int(np.searchsorted(pose.times_ns, t_release)) - 1]  # as let go
    rot = np.array(pb.getMatrixFromQuaternion(row[3:].tolist())).reshape(3, 3)
    lowest = float(np.min((est.shape_points_m @ rot.T)[:, 2]) + row[2])  # type: ignore[attr-defined]
    assert abs(lowest) < 0.003, lowest  # on the table top (z = 0)
    assert np.degrees(np.arccos(rot[2, 2])) < 15.0  # turned back to within half its tip angle


def _cone(est: object, r_bottom_m: float, r_top_m: float, height_m: float = 0.12) -> object:
    """The estimates with a cup of straight sides from ``r_bottom_m`` to ``r_top_m``."""
    from sim.hand_pose import grip_pose

    z = np.linspace(0.0, height_m, 25)
    prof = np.stack([z - height_m / 2, r_bottom_m + (r_top_m - r_bottom_m) * z / height_m], 1)
    ang = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    pts = np.concatenate([np.stack([r * np.cos(ang), r * np.sin(ang), np.full(24, zc)], 1)
                          for zc, r in prof])  # fmt: skip
    t = est.centroid_m[0]  # type: ignore[attr-defined]
    dz = -0.035
    r_hand = r_bottom_m + (r_top_m - r_bottom_m) * (dz + height_m / 2) / height_m
    hands = est.hands_m.copy()  # type: ignore[attr-defined]
    hands[:, 1] = grip_pose("right", t[:2], r_hand, t[2] + dz, approach=(0.0, 1.0), spread=0.8)
    return _with(est, shape_points_m=pts, width_profile_m=prof, hands_m=hands,
                 hands_raw_m=hands.copy(), width_top_m=2 * r_top_m, width_bottom_m=2 * r_bottom_m,
                 width_max_m=2 * r_top_m, height_m=height_m)  # fmt: skip


def test_a_cup_the_open_pads_cannot_clear_where_they_would_close_is_not_grasped(
    tmp_path: Path,
) -> None:
    """A cup 80 mm wide at its centroid but widening to 100 mm: the baseline grasp at the
    centroid would close pads 2.2 cm tall on more than the 85 mm they open to (the body's
    width over the pads' height), wedge it there and carry it away after letting go (it
    did: 12 cm from the target). The robot holds back instead, saying the cup is too wide."""
    est = _cone(scripted_case("low").estimates, 0.030, 0.050)
    r = simulate("low", tmp_path, safe=False, formats=("mcap",), estimates=est)
    assert r.outcome == "not_executed" and "grasp" not in r.events
    ep = read_episode(tmp_path / "out" / "run.mcap")
    reasons = [e.detail.get("reason") for e in ep.require(schema.EVENTS).values
               if e.name == "no_safe_region"]  # fmt: skip
    assert "too_wide" in reasons
