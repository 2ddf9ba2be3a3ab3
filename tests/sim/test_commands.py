"""`handover simulate` / `calibrate-gripper` through the real CLI dispatcher, and the oracle."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from replay.cli import main
from replay.dataset import GroundTruth, write_annotations
from replay.oracle import oracle_estimates
from sim.scripted import scripted_case


def _dataset(root: Path) -> str:
    """A one-recording dataset whose ground truth is the scripted 'low' case."""
    case = scripted_case("low", n_frames=30)
    est = case.estimates
    n = est.n_frames
    gt = GroundTruth(
        container_pose=np.concatenate([est.centroid_m, est.orientation_xyzw], axis=1),
        jug_pose=np.zeros((n, 7)),
        hands_m=est.hands_m,
        hands_px=np.zeros((n, 2, 2, 21, 2)),
        hands_visible=np.ones((n, 2, 2, 21), bool),
        container_masks=np.zeros((n, 2, 4, 8), bool),
        jug_masks=np.zeros((n, 2, 4, 8), bool),
        container_points_m=est.shape_points_m,
        width_profile_m=est.width_profile_m,
    )
    stem = "s0_fi3_fu1_b0_l0"
    (root / "C1" / "rgb").mkdir(parents=True)
    for cam in (1, 2):
        (root / "C1" / "rgb" / f"{stem}_c{cam}.mp4").write_bytes(b"not read by simulate")
    gt.save(root / "C1" / "gt" / f"{stem}.npz")
    write_annotations(root, [{
        "recording_id": f"C1/{stem}", "container_id": "C1", "filling_type": "water",
        "filling_level": 0.5, "mass_kg": case.true_mass_kg, "container_mass_kg": 0.02,
        "filling_mass_kg": est.filling_mass_kg, "width_top_m": est.width_top_m,
        "width_bottom_m": est.width_bottom_m, "height_m": est.height_m,
        "capacity_ml": est.volume_ml, "handover_start_frame": 0, "n_frames": n,
    }])  # fmt: skip
    return f"C1/{stem}"


def test_oracle_estimates_are_the_ground_truth(tmp_path: Path) -> None:
    rid = _dataset(tmp_path)
    gt = GroundTruth.load(tmp_path / "C1" / "gt" / "s0_fi3_fu1_b0_l0.npz", masks=False)
    est = oracle_estimates(rid, gt, {"filling_type": "water", "filling_level": 0.5,
                                     "mass_kg": 0.2, "container_mass_kg": 0.02})  # fmt: skip
    assert est.source == "oracle" and est.filling_class == "water50" and est.mass_kg == 0.2
    np.testing.assert_array_equal(est.centroid_m, gt.container_pose[:, :3])
    np.testing.assert_array_equal(est.hands_m, gt.hands_m)


def test_simulate_oracle_writes_logs_and_scores(tmp_path: Path, capsys: object) -> None:
    _dataset(tmp_path / "ds")
    out = tmp_path / "out"
    code = main(["simulate", str(tmp_path / "ds"), "--estimates", "oracle", "--out", str(out),
                 "--solver-iterations", "30", "--cache-dir", str(tmp_path / "cache")])  # fmt: skip
    assert code == 0
    assert (out / "run.rrd").stat().st_size > 0 and (out / "run.mcap").stat().st_size > 0
    doc = json.loads((out / "scores.json").read_text())
    assert doc["outcome"] == "delivered" and doc["source"] == "oracle"
    assert doc["scores"]["delivery_1"] >= 0.8
    assert not list(out.glob("*.tmp"))


OFFICIAL_HEADER = ("id,container id,scenario,background,illumination,width at the top,"
                   "width at the bottom,height,depth,container capacity,container mass,"
                   "filling type,filling level,filling density,filling mass,object mass,"
                   "handover starting frame,handover start timestamp,handover hand")


def _new_layout(root: Path, index: int = 7) -> Path:
    """The scripted 'low' ground truth as recording ``train/<index>`` of a CCM new-layout
    folder: ``train/view{1,2}/rgb/NNNNNN.mp4`` (not read), ``train/gt/NNNNNN.npz`` and the
    official ``ccm_train_annotation.csv`` (one row: C1, water half full)."""
    old = root.parent / f"{root.name}_old"
    _dataset(old)
    name = f"{index:06d}"
    for cam in (1, 2):
        video = root / "train" / f"view{cam}" / "rgb" / f"{name}.mp4"
        video.parent.mkdir(parents=True)
        video.write_bytes(b"not read by simulate")
    (root / "train" / "gt").mkdir()
    (old / "C1" / "gt" / "s0_fi3_fu1_b0_l0.npz").rename(root / "train" / "gt" / f"{name}.npz")
    case = scripted_case("low", n_frames=30)
    est, g = case.estimates, case.true_mass_kg * 1000
    mm = [v * 1000 for v in (est.width_top_m, est.width_bottom_m, est.height_m)]
    (root / "ccm_train_annotation.csv").write_text(
        f"{OFFICIAL_HEADER}\n{index},1,0,0,0,{mm[0]},{mm[1]},{mm[2]},-1,{est.volume_ml},"
        f"20,3,1,1,{est.filling_mass_kg * 1000},{g},-1,-1,-1\n")  # fmt: skip
    return root


def test_simulate_oracle_on_a_new_layout_ccm_id(tmp_path: Path, capsys: object) -> None:
    """`simulate ROOT/train/NNNNNN --estimator oracle`: the id resolves through the official
    annotation file and the new layout; the run is the old layout's, under the new id. An
    id without an annotation row: one line, exit 2, nothing written."""
    root = _new_layout(tmp_path / "ccm")
    args = ["--solver-iterations", "30", "--cache-dir", str(tmp_path / "cache")]
    out = tmp_path / "out"
    assert main(["simulate", str(root / "train" / "000007"), "--estimator", "oracle",
                 "--out", str(out), *args]) == 0  # fmt: skip
    doc = json.loads((out / "scores.json").read_text())
    assert doc["recording_id"] == "train/000007" and doc["source"] == "oracle"
    _dataset(tmp_path / "old")
    assert main(["simulate", str(tmp_path / "old"), "--estimator", "oracle", "--out",
                 str(tmp_path / "out_old"), *args]) == 0  # fmt: skip
    old = json.loads((tmp_path / "out_old" / "scores.json").read_text())
    assert doc["outcome"] == old["outcome"] == "delivered"
    # the same ground truth, either layout (the official file rounds masses to the mg)
    assert doc["scores"].keys() == old["scores"].keys()
    for k, v in old["scores"].items():
        assert doc["scores"][k] == (v if v is None else pytest.approx(v, abs=1e-3)), k
    # any file of the recording names it too
    video = root / "train" / "view2" / "rgb" / "000007.mp4"
    assert main(["simulate", str(video), "--estimates", "oracle", "--no-log", "--out",
                 str(tmp_path / "out_file"), *args]) == 0  # fmt: skip
    capsys.readouterr()  # type: ignore[attr-defined]
    # an id the annotation file does not know
    for cam in (1, 2):
        (root / "train" / f"view{cam}" / "rgb" / "000999.mp4").write_bytes(b"x")
    bad = tmp_path / "bad"
    assert main(["simulate", str(root / "train" / "000999"), "--estimator", "oracle",
                 "--out", str(bad)]) == 2  # fmt: skip
    err = capsys.readouterr().err  # type: ignore[attr-defined]
    assert err.count("\n") == 1 and "no annotation row for train/000999" in err, err
    assert "ccm_train_annotation.csv" in err
    assert not bad.exists() or not any(bad.iterdir())  # nothing written


def test_simulate_bad_arguments_exit_2_with_one_line(tmp_path: Path, capsys: object) -> None:
    code = main(["simulate", "scripted:nope", "--out", str(tmp_path)])
    assert code == 2
    code = main(["simulate", "scripted:low", "--estimates", str(tmp_path / "missing.npz"),
                 "--out", str(tmp_path)])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err  # type: ignore[attr-defined]
    assert err.count("\n") == 2 and "missing.npz" in err


def test_importing_the_simulator_prints_no_pybullet_banner() -> None:
    """``pybullet build time: ...`` is not printed on every run."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", "import sim.scene; print('ok')"],
                          capture_output=True, text=True, timeout=300, check=True)
    assert done.stdout == "ok\n" and "pybullet" not in done.stderr, done.stderr


def _help(capsys, verb: str) -> str:
    from replay.cli import main

    with pytest.raises(SystemExit):
        main([verb, "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_output_path_that_is_a_file_is_one_line_exit_2(tmp_path, capsys):
    """`simulate --no-log --out FILE` and `demo --out FILE`: one line, exit 2, no traceback."""
    from replay.cli import main

    afile = tmp_path / "afile"
    afile.write_text("x")
    for argv in (["simulate", "scripted:low", "--estimates", "scripted", "--no-log", "--out",
                  str(afile)], ["demo", "--out", str(afile)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "is a file" in err and err.count("\n") == 1 and "Traceback" not in err


def test_synth_out_alone_does_not_render_the_whole_set(tmp_path, capsys):
    from replay.cli import main

    assert main(["synth", "--out", str(tmp_path / "all")]) == 2
    err = capsys.readouterr().err
    assert "--paper" in err and "112" in err and not (tmp_path / "all").exists()


def test_committed_files_are_overwritten_only_when_asked(capsys):
    """calibrate-gripper and train-filling write under out/ unless --update-committed."""
    for verb, default in (("calibrate-gripper", "out/gripper_effort.json"),
                          ("train-filling", "out/filling.pt")):
        text = _help(capsys, verb)
        assert "--update-committed" in text and f"(default: {default})" in text, text


def test_help_has_descriptions_and_defaults(capsys):
    demo = _help(capsys, "demo")
    assert "output folder" in demo and "(default: out/demo)" in demo and "seed of" in demo
    run = _help(capsys, "run")
    assert "--hands" in run and "OpenPose" in run and "(default: auto)" in run
    lode = _help(capsys, "lode")
    assert "image of view 1" in lode and "image of view 2" in lode
    train = _help(capsys, "train-filling")
    assert "passes over the training crops (default: 10)" in train
