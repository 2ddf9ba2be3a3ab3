"""``handover batch``: runs, resume after SIGKILL, failures, bad input, Ray = local.

The batches run the oracle estimator (exact estimates from the ground truth: no
perception, so a run costs one simulation) on two or three of the committed sample
recordings; one test runs the vision estimator on one recording.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pipeline.batch import host_tag, run_batch, sweep_stale_scratch
from pipeline.batch_plan import BatchConfig
from replay import schema
from replay.cli import main
from replay.log import read_episode
from replay.results_table import COLUMNS
from tests.pipeline.conftest import make_dataset, without_view

REPO = Path(__file__).resolve().parents[2]
HANDOVER = [sys.executable, "-c", "import sys; from replay.cli import main; sys.exit(main())"]


def table(results: Path) -> list[dict[str, object]]:
    """The results table as rows, the view command made relative to the results folder."""
    rows = pq.read_table(results / "results.parquet").to_pylist()
    for r in rows:
        r["view_command"] = str(r["view_command"]).replace(str(results), "RESULTS")
    return rows


def test_batch_writes_one_folder_per_run_and_the_table(sample_dataset: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "res"
    code = main(["batch", str(sample_dataset), "--out", str(out), "--estimator", "oracle",
                 "--workers", "2", "--filter", "C[45]/*", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    runs = sorted(p.parent.relative_to(out).as_posix() for p in out.glob("runs/*/*/*/*/DONE.json"))
    assert runs == ["runs/oracle/nosg/C4/s0_fi0_fu0_b0_l0", "runs/oracle/nosg/C5/s1_fi2_fu2_b0_l0",
                    "runs/oracle/sg/C4/s0_fi0_fu0_b0_l0", "runs/oracle/sg/C5/s1_fi2_fu2_b0_l0"]
    for run in runs:
        names = {p.name for p in (out / run).iterdir()}
        assert {"run.rrd", "run.mcap", "scores.json", "DONE.json"} <= names
    assert not (out / ".partial").exists()
    rows = table(out)
    assert [r["run"] for r in rows] == runs
    assert list(rows[0]) == list(COLUMNS)
    by = {(r["container_id"], r["configuration"]): r for r in rows}
    demo = by[("C4", "SG")]
    assert demo["outcome"] == "delivered" and demo["filling"] == "empty" and demo["scenario"] == 1
    assert demo["live_scores_match"] is True  # re-scored from the log = the live scores
    assert 0.0 < demo["delta"] <= 1.0 and demo["est_capacity_ml"] == 296.0
    assert by[("C5", "No-SG")]["scenario"] == 2 and by[("C5", "No-SG")]["filling"] == "rice90"
    for r in rows:
        if r["first_finding_frame"] is not None:
            assert r["view_command"].endswith(f"--frame {r['first_finding_frame']}")
    # a second call finds everything finished and runs nothing
    summary = run_batch(BatchConfig(dataset=sample_dataset, out=out, estimators=("oracle",),
                                    filter=("C[45]/*",), progress=False))
    assert summary.skipped_runs == 4 and summary.done_runs == 0
    assert table(out) == rows


def _batch_cmd(dataset: Path, out: Path) -> list[str]:
    return [*HANDOVER, "batch", str(dataset), "--out", str(out), "--estimator", "oracle",
            "--workers", "2", "--filter", "C[46]/*", "--no-progress", "--tasks-per-worker", "2"]


def test_killed_batch_resumes_to_the_same_table_and_report(sample_dataset: Path,
                                                           tmp_path: Path) -> None:
    """At least 5 real SIGKILLs of the batch's process group at random moments, then a
    resume: the same results table and report as an uninterrupted batch."""
    temp = tmp_path / "temp"  # the batches' TMPDIR: their workers' scratch folders
    temp.mkdir()
    env = {**os.environ, "PYTHONPATH": str(REPO), "TMPDIR": str(temp)}
    ref, killed = tmp_path / "ref", tmp_path / "killed"
    subprocess.run(_batch_cmd(sample_dataset, ref), check=True, env=env, cwd=REPO,
                   capture_output=True, timeout=600)  # fmt: skip
    rng = random.Random(12)
    kills = 0
    for _ in range(40):
        proc = subprocess.Popen(_batch_cmd(sample_dataset, killed), env=env, cwd=REPO,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)  # fmt: skip
        time.sleep(rng.uniform(0.5, 4.0))
        if proc.poll() is not None:
            break  # finished before the kill
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += 1
        for p in killed.rglob("*"):  # never a half-written file outside the scratch folder
            if ".partial" not in p.parts and p.is_file():
                assert not p.name.endswith((".tmp", ".partial")), p
        if kills >= 5 and len(list(killed.glob("runs/*/*/*/*/DONE.json"))) >= 2:
            break
    assert kills >= 5
    subprocess.run(_batch_cmd(sample_dataset, killed), check=True, env=env, cwd=REPO,
                   capture_output=True, timeout=600)  # fmt: skip
    assert table(killed) == table(ref)
    # the killed workers' scratch folders are gone: swept by the resume
    assert not list(temp.glob("handover-batch-*"))
    for res in (ref, killed):
        assert main(["report", str(res), "--out", str(res / "report"), "--no-progress"]) == 0
    for name in ("counts.csv", "challenge.csv", "estimator_table.csv", "heatmaps.csv",
                 "paper_comparison.csv", "scatter_sg_nosg.csv"):
        assert (killed / "report" / name).read_text() == (ref / "report" / name).read_text()


def test_sweep_removes_only_the_scratch_of_dead_processes_of_this_host(tmp_path: Path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    host = host_tag()
    names = {"dead": f"handover-batch-{host}-{dead.pid}-ab_c1234",
             "live": f"handover-batch-{host}-{os.getpid()}-ab_c1234",
             "other_host": f"handover-batch-not-{host}-{dead.pid}-ab_c1234",
             "before_names": "handover-batch-ab_c1234", "unrelated": "unrelated"}
    for name in names.values():
        (tmp_path / name).mkdir()
        (tmp_path / name / "run.rrd").write_bytes(b"x")
    (tmp_path / f"handover-batch-{host}-{dead.pid}-symlink1").symlink_to(tmp_path / "unrelated")
    assert sweep_stale_scratch(tmp_path) == [tmp_path / names["dead"]]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [f"handover-batch-{host}-{dead.pid}-symlink1",
         *(n for k, n in names.items() if k != "dead")])
    assert (tmp_path / "unrelated" / "run.rrd").exists()
    assert sweep_stale_scratch(tmp_path) == []  # a second sweep: nothing left to remove
    assert sweep_stale_scratch(tmp_path / "missing") == []


def test_failing_recording_is_recorded_and_the_batch_goes_on(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]
                                                              ) -> None:
    ds = without_view(make_dataset(tmp_path / "ds", ("demo", "no_region")), "C3", 2)
    out = tmp_path / "res"
    code = main(["batch", str(ds), "--out", str(out), "--estimator", "oracle",
                 "--safe-grasp", "on", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2
    assert "C3/s0_fi1_fu1_b0_l0: view 2 video" in err and "Traceback" not in err
    rows = {r["recording_id"]: r for r in table(out)}
    assert rows["C3/s0_fi1_fu1_b0_l0"]["outcome"] == "failed"
    assert "view 2 video" in rows["C3/s0_fi1_fu1_b0_l0"]["reason"]
    assert rows["C4/s0_fi0_fu0_b0_l0"]["outcome"] == "delivered"


@pytest.mark.parametrize("case", ["no_recordings", "unknown_estimator", "ray_address",
                                  "other_version"])
def test_bad_input_one_line_exit_2_nothing_lost(case: str, sample_dataset: Path,
                                                tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "res"
    out.mkdir()
    (out / "keep.txt").write_text("finished work")
    args = ["batch", str(sample_dataset), "--out", str(out), "--estimator", "oracle",
            "--no-progress"]
    if case == "no_recordings":
        (tmp_path / "empty").mkdir()
        args[1] = str(tmp_path / "empty")
    elif case == "unknown_estimator":
        args[5] = "telepathy"
    elif case == "ray_address":
        (out / "keep.txt").unlink()
        args += ["--executor", "ray", "--address", "127.0.0.1:9", "--filter", "C4/*"]
    else:
        (out / "batch.json").write_text(json.dumps({"format": "handover-batch",
                                                    "format_version": 0}))
    code = main(args)
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("handover batch: error:"), err
    expected = {"no_recordings": "no recordings found",
                "unknown_estimator": "--estimator telepathy: unknown estimator; known: csv:FILE",
                "ray_address": "no Ray head answers", "other_version": "another version"}[case]
    assert expected in err
    if case != "ray_address":
        assert (out / "keep.txt").read_text() == "finished work"
    assert not list(out.glob("runs/*/*/*/*/DONE.json"))


def test_ray_executor_gives_the_local_table(sample_dataset: Path, tmp_path: Path) -> None:
    """The same batch on a local Ray instance with 2 CPUs: identical results table."""
    pytest.importorskip("ray")
    common = {"dataset": sample_dataset, "estimators": ("oracle",), "filter": ("C[46]/*",),
              "seed": 3, "progress": False, "workers": 2}
    run_batch(BatchConfig(out=tmp_path / "local", **common))  # type: ignore[arg-type]
    run_batch(BatchConfig(out=tmp_path / "ray", executor="ray", **common))  # type: ignore[arg-type]
    local, ray = table(tmp_path / "local"), table(tmp_path / "ray")
    assert len(local) == 4 and all(r["seed"] == 3 for r in local)
    assert ray == local


HEAD_2021 = (
    "Configuration ID,Container capacity,Container mass,Filling mass,None,Pasta,Rice,Water,"
    "Filling type,Empty,Half-full,Full,Filling level,Width at the top,Width at the bottom,"
    "Height,Object safety,Distance,Angle difference,Execution time"
)


@pytest.mark.slow
def test_csv_estimator_through_the_registry_reaches_scores_and_table(tmp_path: Path) -> None:
    """``--estimator csv:FILE`` (the registry's, hands and trajectories from the vision
    baseline) on the demo recording with a CORSMAL 2021–22 challenge CSV written here:
    the CSV's capacity, dimensions and masses are the run's estimates, in scores.json, the
    scores and the results table."""
    from replay.scoring import ScoreParameters, grasp_force_n, object_safety

    ds = make_dataset(tmp_path / "ds", ("demo",))
    team = tmp_path / "teams" / "BIT.csv"
    team.parent.mkdir()
    # config id, capacity mL, container mass g, filling mass g, type probs, type, level
    # probs, level, width top / bottom mm, height mm, then the columns we do not read
    # (a top 65 mm wide: the 85 mm gripper must clear the simulated body by 5 mm where it closes)
    team.write_text(HEAD_2021 + "\n0,300,90,0,1,0,0,0,0,1,0,0,0,65,57,95,-1,-1,-1,-1\n")
    out = tmp_path / "res"
    code = main(["batch", str(ds), "--out", str(out), "--estimator", f"csv:{team}",
                 "--safe-grasp", "on", "--no-progress"])  # fmt: skip
    assert code == 0
    run = out / "runs" / "csv-BIT" / "sg" / "C4" / "s0_fi0_fu0_b0_l0"
    doc = json.loads((run / "scores.json").read_text())
    m = doc["measurements"]
    assert doc["source"] == "csv:BIT" and doc["outcome"] == "delivered"
    assert m["estimated_mass_kg"] == pytest.approx(0.090) and m["true_mass_kg"] == 0.086
    p = ScoreParameters()
    psi_f = float(object_safety(grasp_force_n(0.090, p.a_max, p.mu, p.g),
                                grasp_force_n(0.086, p.a_max, p.mu, p.g), p.c))  # fmt: skip
    assert doc["scores"]["object_safety_1"] == pytest.approx(psi_f, rel=1e-9)
    (row,) = table(out)
    assert row["estimator"] == "csv-BIT" and row["configuration"] == "SG"
    assert row["est_capacity_ml"] == 300.0 and row["est_filling"] == "empty"
    assert row["est_width_top_m"] == pytest.approx(0.065)
    assert row["est_width_bottom_m"] == pytest.approx(0.057)
    assert row["est_height_m"] == pytest.approx(0.095)
    assert row["est_container_mass_kg"] == pytest.approx(0.090)
    assert row["est_mass_kg"] == pytest.approx(0.090)
    assert row["psi_f"] == pytest.approx(psi_f, rel=1e-9)
    # the estimator logged its stage into the recording's perception log
    pdir = out / "perception" / "csv-BIT" / "C4" / "s0_fi0_fu0_b0_l0"
    ep = read_episode(pdir / "perception.mcap")
    imported = [e for e in ep.require(schema.EVENTS).values if e.name == "estimates_imported"]
    assert len(imported) == 1 and imported[0].detail["mass_kg"] == pytest.approx(0.090)
    assert ep.metadata["estimator"] == f"csv:{team}"


def test_a_one_row_csv_is_not_every_recordings_in_a_batch(tmp_path: Path) -> None:
    """Our recordings' annotations carry no configuration id, so ``run`` takes a one-row CSV
    as its one recording's; a batch of two must not give that row to both: each csv folder
    fails with what to do, before anything is perceived, and the batch says so."""
    ds = make_dataset(tmp_path / "ds", ("demo", "no_region"))
    team = tmp_path / "BIT.csv"
    team.write_text(HEAD_2021 + "\n0,300,90,0,1,0,0,0,0,1,0,0,0,65,57,95,-1,-1,-1,-1\n")
    out = tmp_path / "res"
    t0 = time.perf_counter()
    s = run_batch(BatchConfig(dataset=ds, out=out, estimators=(f"csv:{team}",),
                              safe_grasp="on", progress=False))  # fmt: skip
    assert s.done_runs == 0 and s.failed_runs == 2
    for key, reason in s.failures:
        assert "one row and no configuration id known" in reason, (key, reason)
        assert "run each recording alone" in reason
    assert time.perf_counter() - t0 < 60  # refused before perceiving (a perception: ~20 s)
    assert not list(out.glob("perception/*/*/*/estimates.npz"))


@pytest.mark.slow
def test_vision_estimator_perceives_once_and_simulates_twice(sample_dataset: Path,
                                                             tmp_path: Path) -> None:
    out = tmp_path / "res"
    s = run_batch(BatchConfig(dataset=sample_dataset, out=out, filter=("C4/*",), progress=False))
    assert s.done_runs == 2 and s.failed_runs == 0
    pdir = out / "perception" / "vision" / "C4" / "s0_fi0_fu0_b0_l0"
    assert {"estimates.npz", "perception.mcap", "perception.rrd", "DONE.json"} <= {
        p.name for p in pdir.iterdir()}
    rows = table(out)
    assert {r["configuration"] for r in rows} == {"SG", "No-SG"}
    assert all(r["perception_mcap"] == "perception/vision/C4/s0_fi0_fu0_b0_l0/perception.mcap"
               for r in rows)
    assert all(r["est_filling"] for r in rows)
