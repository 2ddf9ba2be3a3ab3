"""``handover rescore``: scores recomputed from the raw measurements in .rrd and .mcap logs."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from replay import schema
from replay.cli import main
from replay.log import RunLog, read_episode
from replay.rescore import NEEDED, read_for_rescore, rescore_episode, rescore_file
from replay.scoring import ScoreParameters, grasp_force_n, human_safety, object_safety
from tests.replay.handover_cases import Faults, simulate, write_case


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Path]]:
    d = tmp_path_factory.mktemp("rescore")
    return {
        "ok": write_case(d, "ok"),
        "ne": write_case(d, "ne", Faults(no_region=True), formats=("mcap",)),
        "tip": write_case(d, "tip", Faults(tip_over=True), formats=("mcap",)),
    }


@pytest.mark.parametrize("fmt", ["mcap", "rrd"])
def test_default_parameters_reproduce_the_live_scores_exactly(cases, fmt):
    r = rescore_file(cases["ok"][fmt])
    assert r.live is not None and r.matches_live
    assert np.array_equal(r.scores.as_array(), r.live.as_array())


@pytest.mark.parametrize("case", ["ne", "tip"])
def test_not_executed_and_failed_delivery_reproduce_too(cases, case):
    r = rescore_file(cases[case]["mcap"])
    assert r.matches_live
    if case == "ne":
        assert not r.measurements.executed
        assert math.isnan(r.scores.delivery_1) and math.isnan(r.scores.object_safety_1)
        assert not math.isnan(r.scores.human_safety_1)
    else:
        assert r.scores.delivery_1 == 0.0


def test_other_parameters_follow_the_formulas(cases):
    path = cases["ok"]["mcap"]
    base = rescore_file(path)
    m = base.measurements
    eta = rescore_file(path, ScoreParameters(eta_m=0.3)).scores
    assert eta.delivery_1 == pytest.approx(1 - m.delivery_distance_m / 0.3)
    tight = rescore_file(path, ScoreParameters(phi_rad=0.01)).scores
    assert tight.delivery_1 == 0.0
    wide = rescore_file(path, ScoreParameters(margin_m=0.2)).scores
    assert wide.human_safety_1 == pytest.approx(human_safety(m.min_hand_distance_m, 0.2, 0.995))
    assert wide.human_safety_1 < base.scores.human_safety_1
    at_grasp = rescore_file(path, ScoreParameters(human_distance="at-grasp", margin_m=0.2))
    assert at_grasp.scores.human_safety_1 == pytest.approx(
        human_safety(m.grasp_hand_distance_m, 0.2, 0.995))
    # a_max, mu and g scale F~ and F^ alike (psi_f unchanged) but not the measured force
    p = ScoreParameters(a_max=10.0, mu=0.5)
    other = rescore_file(path, p).scores
    assert other.object_safety_1 == pytest.approx(base.scores.object_safety_1)
    required = float(grasp_force_n(m.true_mass_kg, p.a_max, p.mu, p.g))
    assert other.object_safety_measured_1 == pytest.approx(
        object_safety(m.measured_force_n, required, 0.995))
    assert other.object_safety_measured_1 != pytest.approx(base.scores.object_safety_measured_1)
    assert other.mass_bias_1 == base.scores.mass_bias_1


def test_reads_only_the_needed_entities(cases):
    ep = read_for_rescore(cases["ok"]["rrd"])
    assert set(ep.channels) <= set(NEEDED)
    assert schema.MASSES.path in ep.channels


def test_cli_table_json_and_derived_log(cases, tmp_path, capsys):
    src = cases["ok"]["mcap"]
    assert main(["rescore", str(src), "--eta-m", "0.25", "--json", "--out-log",
                 str(tmp_path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    (result,) = doc["results"]
    assert doc["parameters"]["eta_m"] == 0.25 and not result["matches_live"]
    derived = Path(result["derived_logs"][1])
    assert derived.suffix == ".mcap" and derived.exists()
    for path in result["derived_logs"]:
        ep = read_episode(path)
        scores = ep.require(schema.SCORES)
        live = read_episode(src, entities=[schema.SCORES.path]).require(schema.SCORES)
        assert scores.times_ns.tolist() == live.times_ns.tolist()  # same timelines
        assert scores.frames.tolist() == live.frames.tolist()
        assert scores.values[-1][3] == pytest.approx(result["scores"]["delivery_1"])
        assert ep.metadata["derived_from"] == str(src)
        assert ep.metadata["rescore_parameters"]["eta_m"] == 0.25
        assert ep.metadata["recording_id"] == read_episode(src).metadata["recording_id"]
    assert main(["rescore", str(src), str(cases["ne"]["mcap"])]) == 0
    out = capsys.readouterr().out
    assert "psi_h" in out and "same" in out and "NE" in out


def _foreign_logs(out: Path) -> list[Path]:
    """A valid MCAP and a valid Rerun recording that were not written by handover."""
    import rerun as rr
    from mcap.writer import Writer

    mcap_path = out / "other_tool.mcap"
    with mcap_path.open("wb") as fh:
        w = Writer(fh)
        w.start()
        schema_id = w.register_schema("t", "jsonschema", b"{}")
        ch = w.register_channel("/chatter", "json", schema_id)
        w.add_message(ch, log_time=1, data=b'{"hi": 1}', publish_time=1)
        w.finish()
    rrd_path = out / "other_tool.rrd"
    rec = rr.RecordingStream("someone_else", recording_id="x")
    rec.save(str(rrd_path))
    rec.log("points", rr.Points3D([[0, 0, 0]]))
    rec.disconnect()
    return [mcap_path, rrd_path]


def _without_masses(out: Path) -> Path:
    with RunLog(out, stem="nomass", recording_id="C1/x", formats=("mcap",)) as log:
        log.log(schema.HAND_DISTANCE, np.array([0.3, 0.2, 0.2]), step=8)
        log.log(schema.OUTCOME, "not_executed", step=16)
    return out / "nomass.mcap"


def test_an_executed_run_without_its_delivery_names_the_entity(tmp_path, capsys):
    with RunLog(tmp_path, stem="nodelivery", recording_id="C1/x", formats=("mcap",)) as log:
        log.log_static(schema.MASSES, np.array([0.2, 0.2]))
        log.log(schema.HAND_DISTANCE, np.array([0.3, 0.2, 0.2]), step=8)
        log.log(schema.GRASP_FORCES, np.array([7.5, 7.5, 7.0, 0.3]), step=16)
        log.log(schema.OUTCOME, "delivered", step=24)
    assert main(["rescore", str(tmp_path / "nodelivery.mcap")]) == 2
    err = capsys.readouterr().err
    assert "sim/delivery" in err and "Δ" in err


def test_bad_inputs_one_line_exit_2_and_batch_continues(cases, tmp_path, capsys, monkeypatch):
    good = cases["ok"]["mcap"]
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    foreign = tmp_path / "notes.rrd"
    foreign.write_text("hello, not a log\n")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    nomass = _without_masses(tmp_path)
    with monkeypatch.context() as m:
        m.setattr(schema, "SCHEMA_VERSION", "9.0")
        with RunLog(tmp_path, stem="future", recording_id="C1/x", formats=("mcap",)) as log:
            log.log_static(schema.MASSES, np.array([0.1, 0.1]))
    future = tmp_path / "future.mcap"
    rrd = cases["ok"]["rrd"]
    truncated_rrd = tmp_path / "truncated.rrd"
    truncated_rrd.write_bytes(rrd.read_bytes()[: rrd.stat().st_size * 2 // 3])
    bad = [truncated, foreign, empty, nomass, future, tmp_path / "missing.mcap", truncated_rrd,
           *_foreign_logs(tmp_path)]
    code = main(["rescore", str(good), *map(str, bad), str(cases["ok"]["rrd"])])
    captured = capsys.readouterr()
    assert code == 2
    errors = [line[line.index("error:"):] for line in captured.err.splitlines()
              if "error:" in line]
    assert len(errors) == len(bad)
    assert all(str(p) in e for p, e in zip(bad, errors, strict=True))
    assert "sim/masses" in errors[3]
    assert "9.0" in errors[4]
    assert "Traceback" not in captured.err
    table = captured.out.splitlines()
    assert sum("same" in line for line in table) == 2  # both good logs still re-scored
    assert main(["rescore", str(good), "--c", "2"]) == 2  # a bad parameter: one line, exit 2
    assert "bad parameter" in capsys.readouterr().err


def test_many_copies_rescore_in_one_batch(cases, tmp_path, capsys):
    paths = []
    for i in range(5):
        p = tmp_path / f"copy{i}.mcap"
        shutil.copy(cases["ok"]["mcap"], p)
        paths.append(str(p))
    assert main(["rescore", *paths, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["results"]) == 5 and all(r["matches_live"] for r in doc["results"])


def test_rescore_is_pure_and_deterministic(cases):
    ep = read_for_rescore(cases["ok"]["mcap"])
    a = rescore_episode(ep, ScoreParameters(eta_m=0.4))
    b = rescore_episode(ep, ScoreParameters(eta_m=0.4))
    assert dataclasses.astuple(a.scores) == dataclasses.astuple(b.scores)


@pytest.mark.slow
def test_real_simulator_log_reproduces_live_scores(tmp_path):
    """A real ``handover simulate`` run (a scripted case that grasps and delivers, so every
    score is defined): rescore == live SCORES exactly, from both formats."""
    out = simulate("scripted:low", tmp_path)
    for fmt in ("mcap", "rrd"):
        r = rescore_file(out / f"run.{fmt}")
        assert r.live is not None, "the simulator logged no SCORES"
        assert r.matches_live, (r.scores, r.live)
        assert r.outcome == "delivered" and r.measurements.executed
    other = rescore_file(out / "run.mcap", ScoreParameters(eta_m=0.1, human_distance="at-grasp"))
    m = other.measurements
    assert other.scores.delivery_1 == pytest.approx(max(0.0, 1 - m.delivery_distance_m / 0.1))
    assert m.grasp_hand_distance_m >= m.min_hand_distance_m
