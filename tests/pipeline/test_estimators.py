"""Estimators as plug-ins: the registry, the built-ins, and a test-only package that
registers its own estimator through a real ``handover.estimators`` entry point (installed
with pip into a temporary folder) and runs through ``handover simulate`` and ``run``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from replay import schema
from replay.dataset import RecordingPaths
from replay.errors import InputError
from replay.estimates import Estimates
from replay.estimator import Estimator, OracleEstimator, available, load_estimator
from replay.log import read_episode
from tests.pipeline.conftest import make_dataset

REPO = Path(__file__).resolve().parents[2]
DEMO = REPO / "recordings" / "demo"
PLUGIN = Path(__file__).resolve().parents[1] / "plugins" / "toy_estimator"
HANDOVER = Path(sys.executable).with_name("handover")


def _handover(*args: object, env: dict[str, str] | None = None
              ) -> subprocess.CompletedProcess[str]:  # fmt: skip
    return subprocess.run([HANDOVER, *map(str, args)], capture_output=True, text=True,
                          timeout=600, env=env)  # fmt: skip


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The environment in which the toy package is installed (pip, its own entry point)."""
    target = tmp_path_factory.mktemp("site")
    build = tmp_path_factory.mktemp("build")
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
                    "--no-build-isolation", "--target", str(target), str(PLUGIN)],
                   check=True, timeout=300, cwd=build)  # fmt: skip
    assert list(target.glob("toy_estimator-*.dist-info/entry_points.txt"))
    return {**os.environ, "PYTHONPATH": str(target)}


def test_builtins_are_registered_and_unknown_names_are_one_line() -> None:
    assert {"vision", "oracle", "csv", "npz"} <= set(available())
    with pytest.raises(InputError, match=r"unknown estimator; known: csv:FILE, .*oracle.*vision"):
        load_estimator("nope")
    with pytest.raises(InputError, match="csv:FILE"):
        load_estimator("csv")
    with pytest.raises(InputError, match="takes no argument"):
        load_estimator("oracle:x")
    done = _handover("simulate", DEMO, "--estimator", "nope", "--out", "/nonexistent/x")
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert "unknown estimator; known: csv:FILE" in done.stderr and "toy" not in done.stderr


def test_oracle_estimator_is_the_ground_truth() -> None:
    est = load_estimator("oracle").estimate(DEMO)
    assert isinstance(OracleEstimator(), Estimator)
    assert est.source == "oracle" and est.recording_id == "C4/s0_fi0_fu0_b0_l0"
    assert np.isfinite(est.centroid_m).all() and est.filling_class == "empty"


def test_the_estimates_alias_and_estimator_flags_exclude_each_other(tmp_path: Path) -> None:
    done = _handover("simulate", DEMO, "--estimator", "oracle", "--estimates", "oracle",
                     "--out", tmp_path)  # fmt: skip
    assert done.returncode == 2 and "give one" in done.stderr


@pytest.mark.slow
def test_a_plugin_estimator_through_simulate_and_run(plugin_env: dict[str, str],
                                                     tmp_path: Path) -> None:  # fmt: skip
    sim = _handover("simulate", DEMO, "--estimator", "toy:1.5", "--out", tmp_path / "s",
                    env=plugin_env)  # fmt: skip
    assert sim.returncode == 0, sim.stderr[-2000:]
    doc = json.loads((tmp_path / "s" / "scores.json").read_text())
    m = doc["measurements"]
    assert doc["source"] == "toy"
    assert m["estimated_mass_kg"] == pytest.approx(1.5 * m["true_mass_kg"])
    ep = read_episode(tmp_path / "s" / "run.mcap")
    assert ep.metadata["source"] == "toy"
    mass = ep.channels[schema.MASS_ESTIMATE.path]  # the plug-in's own logging ...
    assert len(mass) > 0 and schema.OUTCOME.path in ep.channels  # ... beside the simulation
    rescored = _handover("rescore", tmp_path / "s" / "run.mcap", "--json")
    assert rescored.returncode == 0, rescored.stderr

    run = _handover("run", DEMO, "--estimator", "toy:2", "--out", tmp_path / "r",
                    "--no-progress", env=plugin_env)  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    assert json.loads((tmp_path / "r" / "scores.json").read_text())["source"] == "toy"
    oracle = load_estimator("oracle").estimate(DEMO)
    est = Estimates.load(tmp_path / "r" / "estimates.npz")
    assert est.mass_kg == pytest.approx(2 * oracle.mass_kg)

    # the same plug-in over a dataset: handover batch resolves it through the registry
    ds = make_dataset(tmp_path / "ds", ("demo",))
    batch = _handover("batch", ds, "--out", tmp_path / "b", "--estimator", "toy:1.5",
                      "--safe-grasp", "on", "--no-progress", env=plugin_env)  # fmt: skip
    assert batch.returncode == 0, batch.stderr[-2000:]
    rid = "C4/s0_fi0_fu0_b0_l0"
    bdoc = json.loads((tmp_path / "b" / "runs" / "toy-1.5" / "sg" / rid / "scores.json"
                       ).read_text())  # fmt: skip
    assert bdoc["source"] == "toy"
    assert bdoc["measurements"]["estimated_mass_kg"] == pytest.approx(1.5 * oracle.mass_kg)
    plog = read_episode(tmp_path / "b" / "perception" / "toy-1.5" / rid / "perception.mcap")
    assert len(plog.require(schema.MASS_ESTIMATE)) > 0  # its own logging, in the batch's log


HEAD_2021 = (
    "Configuration ID,Container capacity,Container mass,Filling mass,None,Pasta,Rice,Water,"
    "Filling type,Empty,Half-full,Full,Filling level,Width at the top,Width at the bottom,"
    "Height,Object safety,Distance,Angle difference,Execution time"
)


@pytest.mark.slow
def test_csv_estimator_through_run(tiny_recording: RecordingPaths, tmp_path: Path) -> None:
    """A challenge CSV's properties on the vision baseline's trajectories, in one run."""
    csv = tmp_path / "team_a.csv"
    csv.write_text(HEAD_2021 + "\n"
                   "7,520,12,-1,0.1,0.1,0.1,0.7,3,0.0,0.2,0.8,2,98,-1,119,-1,-1,-1,-1\n")
    out = tmp_path / "out"
    done = _handover("run", tiny_recording.root, "--estimator", f"csv:{csv}", "--out", out,
                     "--masks", "gt", "--hands", "none", "--no-progress")  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    est = Estimates.load(out / "estimates.npz")
    assert est.source == "csv:team_a" and est.volume_ml == 520.0
    assert est.filling_class == "water90" and np.isfinite(est.centroid_m).any()
    ep = read_episode(out / "run.mcap")
    assert schema.CONTAINER_CENTROID.path in ep.channels  # the vision stages, logged
    names = [e.name for e in ep.require(schema.EVENTS).values]
    assert "estimates_imported" in names
    missing = _handover("run", tiny_recording.root, "--estimator", f"csv:{tmp_path}/no.csv",
                        "--out", out)  # fmt: skip
    assert missing.returncode == 2 and "no.csv: CSV not found" in missing.stderr


def test_csv_estimator_builds_on_the_vision_estimates_it_is_given(tmp_path: Path) -> None:
    """``settings["vision_estimates"]`` (what ``handover batch`` passes): the CSV's
    properties on the trajectories it returns, asked once, nothing perceived; estimates of
    another recording are refused in one line."""
    import dataclasses

    from replay.estimator import EstimatorOptions

    given = load_estimator("oracle").estimate(DEMO)
    asked: list[object] = []

    def vision_estimates(recording: object) -> Estimates:
        asked.append(recording)
        return given

    csv = tmp_path / "BIT.csv"
    csv.write_text(HEAD_2021 + "\n0,300,90,0,1,0,0,0,0,1,0,0,0,85,57,95,-1,-1,-1,-1\n")
    options = EstimatorOptions(settings={"vision_estimates": vision_estimates})
    est = load_estimator(f"csv:{csv}", options).estimate(DEMO)
    assert asked == [DEMO]
    assert est.source == "csv:BIT" and est.volume_ml == 300.0
    assert est.mass_kg == pytest.approx(0.090) and est.height_m == pytest.approx(0.095)
    np.testing.assert_array_equal(est.centroid_m, given.centroid_m)  # the given trajectories
    other = dataclasses.replace(given, recording_id="C1/s0_fi0_fu0_b0_l0")
    wrong = EstimatorOptions(settings={"vision_estimates": lambda recording: other})
    with pytest.raises(InputError, match="vision estimates given are of C1/s0_fi0_fu0_b0_l0"):
        load_estimator(f"csv:{csv}", wrong).estimate(DEMO)
