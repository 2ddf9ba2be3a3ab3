"""Failure detectors: each one on a log with its failure and on one without."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from replay import diagnose as dx
from replay import diagnose_perception as dxp
from replay import schema
from replay.cli import main
from replay.findings import Finding
from replay.log import read_episode
from tests.replay.handover_cases import Faults, write_case

GOLDEN_DIR = Path(__file__).resolve().parents[2] / "recordings" / "golden"
CASES: dict[str, Faults] = {
    "clean": Faults(),
    "clean_nogt": Faults(gt=False),
    "target_switch": Faults(target_switch=True),
    "switch_contact": Faults(target_switch=True, switch_contact=True),
    "wrong_object": Faults(wrong_object=True),
    "wrong_object_nogt": Faults(wrong_object=True, gt=False),
    "hand_missing": Faults(hand_missing=True),
    "hand_bone": Faults(hand_bone=True),
    "hand_jump": Faults(hand_jump=True),
    "hands_swapped": Faults(hands_swapped=True),
    "hands_swapped_nogt": Faults(hands_swapped=True, gt=False),
    "no_region": Faults(no_region=True),
    "arm_stuck": Faults(arm_stuck=True),
    "slip": Faults(slip=True),
    "drop": Faults(drop=True),
    "tip_over": Faults(tip_over=True),
    "miss": Faults(miss=True),
    "mismatch": Faults(mismatch=True),
}


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("diagnose")
    return {name: write_case(d, name, f, formats=("mcap",))["mcap"] for name, f in CASES.items()}


@pytest.fixture(scope="module")
def episodes(logs):
    return {name: read_episode(p) for name, p in logs.items()}


# detector, case with the failure, expected kind, expected frame range (overlap), severity
POSITIVE = [
    (dx.detect_target_switching, "target_switch", "target_switching", (45, 51), "warn"),
    (dx.detect_target_switching, "switch_contact", "target_switching", (45, 51), "error"),
    (dxp.detect_wrong_object, "wrong_object", "wrong_object", (40, 55), "error"),
    (dxp.detect_wrong_object, "wrong_object_nogt", "wrong_object", (40, 55), "error"),
    (dxp.detect_hand_pose_failures, "hand_missing", "hand_missing", (40, 50), "warn"),
    (dxp.detect_hand_pose_failures, "hand_bone", "hand_implausible", (30, 34), "error"),
    (dxp.detect_hand_pose_failures, "hand_jump", "hand_jump", (25, 26), "warn"),
    (dxp.detect_hand_pose_failures, "hands_swapped", "hands_swapped", (50, 60), "error"),
    (dxp.detect_hand_pose_failures, "hands_swapped_nogt", "hands_swapped", (50, 60), "error"),
    (dx.detect_no_safe_region, "no_region", "no_safe_region", (20, 70), "error"),
    (dx.detect_not_executed, "no_region", "not_executed", None, "error"),
    (dx.detect_arm_cannot_follow, "arm_stuck", "arm_cannot_follow", (30, 30), "error"),
    (dx.detect_slip_or_drop, "slip", "slip", (100, 105), "warn"),  # delivered all the same
    (dx.detect_slip_or_drop, "drop", "drop", (100, 137), "error"),
    (dx.detect_delivery_failure, "tip_over", "tip_over", (138, 138), "error"),
    (dx.detect_delivery_failure, "miss", "missed_delivery", (138, 138), "error"),
    (dxp.detect_perception_sim_mismatch, "mismatch", "perception_sim_mismatch", (40, 70),
     "error"),
]


@pytest.mark.parametrize(("detector", "case", "kind", "frames", "severity"), POSITIVE,
                         ids=[f"{p[0].__name__}-{p[1]}" for p in POSITIVE])
def test_detector_finds_its_failure(episodes, detector, case, kind, frames, severity):
    found = [f for f in detector(episodes[case]) if f.kind == kind and f.severity == severity]
    assert found, f"{detector.__name__} missed {kind} ({severity}) in {case}"
    f = found[0]
    if frames is not None:
        assert f.frame_start <= frames[1] and f.frame_end >= frames[0], f.frames
        assert abs(f.frame_start - frames[0]) <= 2, f.frames
    json.dumps(f.as_dict())  # evidence is JSON-ready


@pytest.mark.parametrize("detector", list(dx.DETECTORS.values()),
                         ids=list(dx.DETECTORS))
@pytest.mark.parametrize("case", ["clean", "clean_nogt"])
def test_detector_is_quiet_on_a_clean_run(episodes, detector, case):
    assert detector(episodes[case]) == []


def test_detectors_do_not_blame_each_other(episodes):
    """Each injected failure shows up as its own kind, not as a cascade of others."""
    expected = {
        "hand_missing": {"hand_missing"},
        "hands_swapped": {"hands_swapped"},
        "hands_swapped_nogt": {"hands_swapped"},
        "tip_over": {"tip_over"},
        "miss": {"missed_delivery"},
        "slip": {"slip"},
        "target_switch": {"target_switching"},
        "no_region": {"no_safe_region", "not_executed"},
        "arm_stuck": {"arm_cannot_follow", "not_executed"},
    }
    for case, kinds in expected.items():
        assert {f.kind for f in dx.diagnose(episodes[case])} == kinds, case


def test_target_switch_evidence_says_whether_a_hand_contact_follows(episodes):
    (quiet,) = dx.detect_target_switching(episodes["target_switch"])
    (touch,) = dx.detect_target_switching(episodes["switch_contact"])
    assert quiet.evidence["hand_contact_follows"] is False
    assert touch.evidence["hand_contact_follows"] is True
    assert touch.evidence["hand_contact"]["frame"] >= touch.frame_start


def test_wrong_object_evidence_names_the_method(episodes):
    with_gt = dxp.detect_wrong_object(episodes["wrong_object"])
    without = dxp.detect_wrong_object(episodes["wrong_object_nogt"])
    assert {f.evidence["method"] for f in with_gt} == {"gt_mask_overlap"}
    assert with_gt[0].evidence["mean_overlap_jug_1"] > 0.5
    assert "hand_consistency" in {f.evidence["method"] for f in without}


def test_overlap_fraction_of_polygons():
    import numpy as np

    sq = np.array([[0, 0], [100, 0], [100, 100], [0, 100]], float)
    assert dxp.overlap_fraction(sq, sq) == pytest.approx(1.0, abs=0.02)
    assert dxp.overlap_fraction(sq, sq + [50, 0]) == pytest.approx(0.5, abs=0.02)
    assert dxp.overlap_fraction(sq, sq + [200, 0]) == 0.0


def _even_odd_reference(polys: list, lo, step: float, nx: int, ny: int):
    """Cell centres inside each polygon by the plain even-odd test, cell by cell."""
    import numpy as np

    out = []
    for poly in polys:
        grid = np.zeros((ny, nx), dtype=bool)
        for r in range(ny):
            y = lo[1] + (r + 0.5) * step
            for i in range(nx):
                x = lo[0] + (i + 0.5) * step
                inside = False
                for (x0, y0), (x1, y1) in zip(poly, np.roll(poly, -1, axis=0), strict=True):
                    if y0 != y1 and min(y0, y1) <= y < max(y0, y1):
                        inside ^= x < x0 + (y - y0) * ((x1 - x0) / (y1 - y0))
                grid[r, i] = inside
        out.append(grid)
    return out


def test_rasterise_equals_the_plain_even_odd_rule():
    """The scanline rasteriser gives, cell for cell, what the even-odd test gives for every
    cell centre: random star-shaped and self-crossing polygons of several sizes."""
    import numpy as np

    rng = np.random.default_rng(7)
    for n in (3, 5, 12, 40):
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        star = np.stack([np.cos(ang), np.sin(ang)], 1) * rng.uniform(5, 60, (n, 1)) + 50
        messy = rng.uniform(0, 30, (n, 2))  # edges crossing each other
        polys = [star, messy]
        got = dxp._rasterise(polys)
        both = np.concatenate(polys)
        lo, hi = both.min(axis=0), both.max(axis=0)
        step = max(float(np.max(hi - lo)) / dxp._RASTER_PX, 1e-9)
        nx, ny = (int(v) + 1 for v in np.ceil((hi - lo) / step))
        want = _even_odd_reference(polys, lo, step, nx, ny)
        assert got.shape == (2, ny, nx)
        assert (got[0] == want[0]).all() and (got[1] == want[1]).all()


@pytest.mark.parametrize("name", sorted(p.stem for p in GOLDEN_DIR.glob("*.mcap")))
def test_findings_do_not_read_the_entities_left_out(name: str):
    """Reading a golden log without ``NOT_READ`` (as the results table does) gives the same
    findings, to the last field."""
    path = GOLDEN_DIR / f"{name}.mcap"
    full = dx.diagnose(read_episode(path))
    lean = dx.diagnose(read_episode(path, exclude=dx.NOT_READ))
    assert [f.as_dict() for f in lean] == [f.as_dict() for f in full]


def test_case_findings_do_not_read_the_entities_left_out(logs, episodes):
    """The same on every synthetic failure case."""
    for name, path in logs.items():
        lean = dx.diagnose(read_episode(path, exclude=dx.NOT_READ))
        assert [f.as_dict() for f in lean] == [f.as_dict() for f in dx.diagnose(episodes[name])]


def test_finding_validates_kind_and_severity():
    with pytest.raises(ValueError):
        Finding("bad_kind", 0, 1, "warn", "x")
    with pytest.raises(ValueError):
        Finding("slip", 0, 1, "fatal", "x")


def test_cli_json_and_findings_as_events_on_the_timelines(logs, tmp_path, capsys):
    src = logs["tip_over"]
    assert main(["diagnose", str(src), str(logs["clean"]), "--json", "--out-log",
                 str(tmp_path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    first, clean = doc["results"]
    assert [f["kind"] for f in first["findings"]] == ["tip_over"] and clean["findings"] == []
    for path in first["derived_logs"]:
        ep = read_episode(path)
        events = ep.require(schema.EVENTS)
        names = [e.name for e in events.values]
        assert names == ["finding"]
        assert events.values[0].detail["kind"] == "tip_over"
        assert events.values[0].level == "error"
        assert int(events.frames[0]) == first["findings"][0]["frame_start"]
        assert ep.metadata["derived_by"] == "diagnose"
        assert ep.metadata["recording_id"] == "C1/s0_fi3_fu2_b0_l0"


def test_cli_text_and_bad_input(logs, tmp_path, capsys):
    bogus = tmp_path / "bogus.mcap"
    bogus.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    code = main(["diagnose", str(logs["slip"]), str(bogus), str(logs["miss"])])
    captured = capsys.readouterr()
    assert code == 2
    assert "slip" in captured.out and "missed_delivery" in captured.out
    assert str(bogus) in captured.err and "Traceback" not in captured.err


def test_diagnose_is_deterministic(episodes):
    a = [f.as_dict() for f in dx.diagnose(episodes["wrong_object_nogt"])]
    b = [f.as_dict() for f in dx.diagnose(episodes["wrong_object_nogt"])]
    assert a == b


@pytest.mark.slow
def test_wrong_object_methods_agree_on_a_real_perception_run(tmp_path):
    """``handover run`` (tracker masks, perception + simulation) on the jug-crossing sample:
    the detector without ground truth (size/motion/hand consistency) agrees with the
    ground-truth mask overlap about when the tracker sat on the jug."""
    import dataclasses
    import subprocess
    import sys

    from tests.replay.handover_cases import RECORDINGS

    exe = Path(sys.executable).with_name("handover")
    done = subprocess.run([str(exe), "run", str(RECORDINGS / "jug_crossing"), "--out",
                           str(tmp_path), "--no-progress"], capture_output=True, text=True,
                          timeout=900, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    ep = read_episode(tmp_path / "run.mcap")
    assert any(p.endswith("gt/jug/mask") for p in ep.channels), "the run logs GT masks"
    with_gt = dxp.detect_wrong_object(ep)
    blind = dataclasses.replace(
        ep, channels={k: v for k, v in ep.channels.items()
                      if "/gt/" not in k and k != schema.META_GROUND_TRUTH.path},
        metadata={k: v for k, v in ep.metadata.items() if k != "ground_truth"})
    without = dxp.detect_wrong_object(blind)
    errors = [f for f in without if f.severity == "error"]

    def near(f: Finding, others: list[Finding]) -> bool:
        return any(f.frame_start <= g.frame_end + 5 and f.frame_end >= g.frame_start - 5
                   for g in others)

    on_jug = [f for f in with_gt if f.evidence["mean_overlap_jug_1"] > 0.3]
    for g in on_jug:  # every stretch on the jug is noticed without ground truth
        assert near(g, without), (g.frames, [f.frames for f in without])
    for f in errors:  # and every blind error is a real tracking failure per ground truth
        assert near(f, with_gt), (f.frames, [g.frames for g in with_gt])
    if not with_gt:
        assert not errors, [f.frames for f in errors]


def _with_channel(ep, path, values):
    import dataclasses

    ch = ep.channels[path]
    return dataclasses.replace(ep, channels={**ep.channels,
                                             path: dataclasses.replace(ch, values=values)})


def test_one_region_sliding_is_not_a_target_switch(episodes):
    """The demo's old false alarm: consecutive intervals that do not overlap while the region
    has one part (it slides as the hand moves) are no switch; with two parts they are."""
    import numpy as np

    ep = episodes["target_switch"]
    iv = np.array(ep.channels[schema.SAFE_REGION_INTERVAL.path].values, dtype=np.float64)
    one_part = iv.copy()
    one_part[:, 2] = 1.0
    assert dx.detect_target_switching(_with_channel(ep, schema.SAFE_REGION_INTERVAL.path,
                                                    one_part)) == []
    (f,) = dx.detect_target_switching(ep)
    assert f.evidence["switches"][0]["n_parts"] == 2.0


def test_robot_collision_names_frames_force_and_links(episodes):
    """Table force above the threshold → a robot_collision with its frames and the links
    (from the per-link forces); ≥ 50 N is an error, a light touch a warning; a hand hit is
    always an error."""
    import numpy as np

    ep = episodes["clean"]
    forces = ep.channels[schema.CONTACT_FORCES.path]
    v = np.array(forces.values, dtype=np.float64)
    sel = (forces.frames >= 120) & (forces.frames <= 125)
    per_link = np.zeros((len(v), 20))
    v[sel, 3], per_link[sel, 8] = 300.0, 300.0
    import dataclasses

    from replay.log import Channel

    chans = {**ep.channels,
             schema.CONTACT_FORCES.path: dataclasses.replace(forces, values=v),
             schema.ROBOT_LINK_CONTACT_FORCES.path: Channel(
                 schema.ROBOT_LINK_CONTACT_FORCES, forces.frames, forces.times_ns, per_link)}
    (f,) = dx.detect_robot_collision(dataclasses.replace(ep, channels=chans))
    assert (f.frame_start, f.frame_end, f.severity) == (120, 125, "error")
    assert f.evidence["links"] == {"finger_left": 300.0} and f.evidence["with"] == "table"
    v[sel, 3] = 8.0
    chans[schema.CONTACT_FORCES.path] = dataclasses.replace(forces, values=v)
    (light,) = dx.detect_robot_collision(dataclasses.replace(ep, channels=chans))
    assert light.severity == "warn"
    v[sel, 3], v[sel, 2] = 0.0, 3.0
    chans[schema.CONTACT_FORCES.path] = dataclasses.replace(forces, values=v)
    (hand,) = dx.detect_robot_collision(dataclasses.replace(ep, channels=chans))
    assert hand.severity == "error" and hand.evidence["with"] == "hands"


def test_a_ground_truth_log_is_not_diagnosed_as_a_run(capsys):
    """A recording's ground-truth log has neither a run nor a perception: one line, exit 2,
    not "no findings"."""
    gt = Path(__file__).resolve().parents[2] / "recordings" / "demo" / "C4" / "gt"
    assert main(["diagnose", str(gt / "s0_fi0_fu0_b0_l0.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "neither a run nor a perception" in err


@pytest.mark.parametrize("percent", [50, 80, 95])
def test_a_truncated_log_says_so_and_invents_no_failure(percent, tmp_path, capsys):
    """The demo's golden (delivered, no findings) cut anywhere: no "no grasp" before the
    grasp was logged, no drop from a release not logged; marked truncated, with a warning."""
    golden = Path(__file__).resolve().parents[2] / "recordings" / "golden" / "demo.mcap"
    data = golden.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) * percent // 100])
    assert main(["diagnose", str(cut), "--allow-truncated", "--json"]) == 0
    out, err = capsys.readouterr()
    (result,) = json.loads(out)["results"]
    assert result["truncated"] is True and result["findings"] == []
    assert err.startswith(f"warning: {cut}: truncated log read with --allow-truncated")
    assert main(["diagnose", str(golden), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["results"][0]["truncated"] is False
