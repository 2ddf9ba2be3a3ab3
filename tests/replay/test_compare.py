"""``handover compare``: presence, timelines, shapes, values within per-unit tolerances."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from replay import schema
from replay.cli import main
from replay.compare import compare_episodes
from replay.log import read_episode
from replay.testing import GoldenMismatchError, assert_matches_golden
from replay.tolerances import default_tolerances, load_tolerances, parse_tolerances
from tests.replay.handover_cases import Faults, write_case


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("compare")
    a = write_case(d, "a")
    b = write_case(d / "again", "a")  # same inputs + seed, written again
    slip = write_case(d, "slip", Faults(slip=True), formats=("mcap",))
    other_seed = write_case(d, "seed1", seed=1, formats=("mcap",))
    return {"mcap": a["mcap"], "rrd": a["rrd"], "again": b["mcap"], "again_rrd": b["rrd"],
            "slip": slip["mcap"], "seed1": other_seed["mcap"]}


def test_same_run_matches_across_formats_and_rewrites(logs, capsys):
    assert main(["compare", str(logs["mcap"]), str(logs["rrd"])]) == 0
    assert "MATCH" in capsys.readouterr().out
    assert main(["compare", str(logs["rrd"]), str(logs["again"])]) == 0
    assert main(["compare", str(logs["again_rrd"]), str(logs["mcap"])]) == 0


def test_value_divergence_reports_entity_frame_expected_and_got(logs, capsys):
    assert main(["compare", str(logs["mcap"]), str(logs["slip"]), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert not doc["matched"]
    first = doc["first"]
    assert first["entity"] == schema.CONTACT_FORCES.path
    assert first["check"] == "value" and first["index"] == "container_n"
    assert first["frame"] == 100  # step 800: the slip starts
    assert float(first["expected"]) == pytest.approx(14.2) and float(first["got"]) == 0.0
    assert doc["n_diverging_entities"] == 1
    assert main(["compare", str(logs["mcap"]), str(logs["slip"])]) == 1
    out = capsys.readouterr().out
    assert out.startswith("MISMATCH") and "first divergence: sim/contact_forces frame 100" in out


def test_noise_from_another_seed_is_caught_then_tolerated(logs, tmp_path):
    with pytest.raises(GoldenMismatchError) as exc:
        assert_matches_golden(logs["seed1"], logs["mcap"])
    assert "first divergence" in str(exc.value)
    loose = tmp_path / "loose.toml"
    loose.write_text('[units]\n_m = { abs = 0.05 }\npx = { abs = 5.0 }\n'
                     '[records]\nignore_keys = ["seed"]\n')
    assert assert_matches_golden(logs["seed1"], logs["mcap"], loose).matched


def _episodes(logs):
    return read_episode(logs["mcap"]), read_episode(logs["rrd"])


def test_presence_timeline_and_shape_checks(logs):
    golden, cand = _episodes(logs)
    tol = default_tolerances()
    path = schema.HAND_DISTANCE.path
    missing = dataclasses.replace(cand, channels={k: v for k, v in cand.channels.items()
                                                  if k != path})
    (d,) = compare_episodes(golden, missing, tol).divergences
    assert (d.entity, d.check) == (path, "presence")
    ch = cand.channels[path]
    assert d.frame == int(golden.channels[path].frames[0])  # where the entity's rows begin
    shorter = dataclasses.replace(ch, frames=ch.frames[:-1], times_ns=ch.times_ns[:-1],
                                  values=ch.values[:-1])
    (d,) = compare_episodes(golden, dataclasses.replace(
        cand, channels={**cand.channels, path: shorter}), tol).divergences
    assert d.check == "timeline" and d.expected == f"{len(ch)} rows"
    shifted = dataclasses.replace(ch, times_ns=ch.times_ns + 1)
    (d,) = compare_episodes(golden, dataclasses.replace(
        cand, channels={**cand.channels, path: shifted}), tol).divergences
    assert d.check == "timeline" and d.frame == int(ch.frames[0])
    wide = dataclasses.replace(ch, values=np.pad(ch.values, ((0, 0), (0, 1))))
    (d,) = compare_episodes(golden, dataclasses.replace(
        cand, channels={**cand.channels, path: wide}), tol).divergences
    assert d.check == "shape"
    nudged = ch.values.copy()
    nudged[7, 2] += 2e-5  # 20 µm: beyond the default 10 µm for _m
    (d,) = compare_episodes(golden, dataclasses.replace(
        cand, channels={**cand.channels, path: dataclasses.replace(ch, values=nudged)}),
        tol).divergences
    assert (d.check, d.index, d.frame) == ("value", "min_m", int(ch.frames[7]))
    nudged[7, 2] -= 1.5e-5  # 5 µm: within
    assert compare_episodes(golden, dataclasses.replace(
        cand, channels={**cand.channels, path: dataclasses.replace(ch, values=nudged)}),
        tol).matched


def test_per_entity_field_and_ignore_overrides(logs, tmp_path):
    tol_file = tmp_path / "tol.json"
    tol_file.write_text(json.dumps({"entities": {
        "sim/contact_forces": {"fields": {"container_n": {"abs": 20.0}}}}}))
    assert main(["compare", str(logs["mcap"]), str(logs["slip"]), "--tolerances",
                 str(tol_file)]) == 0
    toml = tmp_path / "tol.toml"
    toml.write_text('[entities."sim/contact_forces"]\nignore = true\n')
    assert main(["compare", str(logs["mcap"]), str(logs["slip"]), "--tolerances",
                 str(toml)]) == 0
    assert_matches_golden(logs["slip"], logs["mcap"], ignore=("sim/contact_forces",))


def test_quaternion_sign_does_not_matter(logs):
    golden, cand = _episodes(logs)
    path = schema.SIM_CONTAINER_POSE.path
    ch = cand.channels[path]
    flipped = ch.values.copy()
    flipped[:, 3:] *= -1
    assert compare_episodes(golden, dataclasses.replace(cand, channels={
        **cand.channels, path: dataclasses.replace(ch, values=flipped)})).matched


@pytest.mark.parametrize(("name", "text", "needle"), [
    ("syntax.toml", "[units\n", "not valid TOML"),
    ("unit.toml", "[units]\n_furlong = { abs = 1 }\n", "_furlong"),
    ("neg.toml", "[units]\n_m = { abs = -1 }\n", "units._m.abs"),
    ("key.toml", '[entities."scores"]\nabsolute = 1\n', "absolute"),
    ("section.json", '{"defaults": {}}', "defaults"),
    ("syntax.json", "{", "not valid JSON"),
])
def test_bad_tolerance_file_is_one_line_exit_2(logs, tmp_path, capsys, name, text, needle):
    f = tmp_path / name
    f.write_text(text)
    assert main(["compare", str(logs["mcap"]), str(logs["rrd"]), "--tolerances", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and str(f) in err


def test_unreadable_inputs_exit_2(logs, tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"PK\x03\x04 a zip file")
    assert main(["compare", str(logs["mcap"]), str(junk)]) == 2
    assert main(["compare", str(tmp_path / "nope.rrd"), str(logs["mcap"])]) == 2
    assert main(["compare", str(logs["mcap"]), str(logs["rrd"]), "--tolerances",
                 str(tmp_path / "absent.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all("handover compare: error:" in line for line in err)


def test_parse_tolerances_defaults_and_overrides():
    tol = parse_tolerances({"units": {"_n": {"abs": 0.5}}})
    assert tol.for_unit("_n").abs == 0.5 and tol.for_unit("_m") == default_tolerances().for_unit(
        "_m")
    assert load_tolerances(None) == default_tolerances()


def test_logs_of_other_recordings_or_truncated_say_so_first(tmp_path, capsys):
    """Two golden logs of different recordings: the comparison says so before its first
    divergence (text and JSON); a truncated log read with --allow-truncated is named too."""
    golden = Path(__file__).resolve().parents[2] / "recordings" / "golden"
    demo, other = golden / "demo.mcap", golden / "clear_region.mcap"
    assert main(["compare", str(demo), str(other)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert lines[1] == ("note: the logs are of different recordings: golden C4/s0_fi0_fu0_b0_l0,"
                        " candidate C5/s1_fi2_fu2_b0_l0")
    assert lines[2].startswith("first divergence:")
    assert main(["compare", str(demo), str(other), "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["notes"] == [lines[1][len("note: "):]]
    assert main(["compare", str(demo), str(demo)]) == 0
    assert "note:" not in capsys.readouterr().out  # the same log: nothing to note
    cut = tmp_path / "cut.mcap"
    data = demo.read_bytes()
    cut.write_bytes(data[:len(data) * 9 // 10])
    assert main(["compare", str(demo), str(cut), "--allow-truncated"]) == 1
    assert "note: the candidate log is truncated" in capsys.readouterr().out
