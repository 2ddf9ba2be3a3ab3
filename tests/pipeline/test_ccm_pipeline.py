"""Real CCM folders through the pipeline: `run` without an annotation row, `evaluate` over a
real-layout root (property metrics, named outcomes), the oracle on real data. The dataset
is built at test time by :mod:`tests.ccm_fixture` (skips without ../shared)."""

from __future__ import annotations

from pathlib import Path

import pytest

from perception.recording import open_recording
from tests.ccm_fixture import (
    GOOD,
    MISSING_VIEW2,
    SHORT_VIEW2,
    UNANNOTATED,
    build_new_layout,
    build_old_layout,
)


@pytest.fixture(scope="module")
def ccm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The real-layout dataset (:func:`tests.ccm_fixture.build_new_layout`), once here."""
    return build_new_layout(tmp_path_factory.mktemp("ccm"))


def test_unannotated_recording_perceives_with_a_warning_and_cannot_run(ccm: Path,
                                                                      tmp_path: Path,
                                                                      capsys) -> None:  # fmt: skip
    from replay.cli import main

    rec = open_recording(ccm / "train" / f"{UNANNOTATED:06d}")
    assert rec.annotation is None and rec.container_id is None
    (warning,) = rec.warnings
    assert warning.startswith("annotation_missing: no row for train/999999 in ")
    out = tmp_path / "run"
    assert main(["run", str(ccm / "train" / f"{UNANNOTATED:06d}"), "--out", str(out),
                 "--no-progress", "--max-frames", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no annotation row for train/999999" in err[0]
    assert not out.exists() or not any(out.iterdir())


def test_evaluate_over_a_real_layout_root(ccm: Path, tmp_path: Path, capsys) -> None:
    """Property metrics against the official annotation where it applies; the bad inputs
    are listed with their named outcome and a warning, the rest goes on."""
    import json

    from perception.perceive import PerceptionConfig
    from pipeline.evaluate import evaluate_root

    doc = evaluate_root(ccm, tmp_path / "eval", PerceptionConfig(max_frames=4), progress=False)
    by_id = {r["recording_id"]: r for r in doc["recordings"]}
    assert by_id[f"train/{GOOD:06d}"]["outcome"] == "properties_only"
    assert by_id[f"train/{SHORT_VIEW2:06d}"]["outcome"] == "properties_only"
    assert by_id[f"train/{MISSING_VIEW2:06d}"]["outcome"] == "missing_view"
    assert by_id[f"train/{UNANNOTATED:06d}"]["outcome"] == "annotation_missing"
    good = by_id[f"train/{GOOD:06d}"]
    assert good["centroid_error_mm"] is None and good["hand_error_mm"] is None  # no trajectories
    assert good["filling_true"] == "empty"  # a transparent wine glass, empty
    assert doc["summary"]["outcomes"] == {"properties_only": 2, "missing_view": 1,
                                          "annotation_missing": 1}
    err = capsys.readouterr().err
    assert "warning: train/000041: missing_view" in err
    assert "warning: train/999999: annotation_missing" in err
    saved = json.loads((tmp_path / "eval" / "evaluation.json").read_text())
    assert saved["summary"]["n_recordings"] == 2
    assert (tmp_path / "eval" / "evaluation.png").stat().st_size > 0


def test_oracle_on_real_data_gives_the_annotated_properties(ccm: Path, tmp_path: Path,
                                                            capsys) -> None:  # fmt: skip
    """The oracle on a real recording (no per-frame ground truth): the annotation's
    properties over perception's trajectories, as `import-estimates oracle` makes them, and
    as `simulate --estimates oracle` now runs them, in either layout."""
    import json

    from perception.importers import import_estimates
    from perception.perceive import PerceptionConfig
    from perception.perceive_log import perceive_to_dir
    from replay import schema
    from replay.cli import main
    from replay.log import read_episode

    root, rid = build_old_layout(tmp_path / "old")
    _, est_path = perceive_to_dir(root / rid, tmp_path / "p", PerceptionConfig(max_frames=3),
                                  formats=(), progress=False)  # fmt: skip
    capsys.readouterr()  # perceive's own warnings (the real hand detector finds no hand here)
    est = import_estimates("oracle", est_path, str(root / rid))
    assert est.source == "oracle" and est.recording_id == rid
    assert (est.height_m, est.width_top_m, est.mass_kg, est.container_mass_kg) == (
        0.136, 0.081, 0.134, 0.134)
    assert est.filling_class == "empty" and est.n_frames == 3
    args = ["--solver-iterations", "30", "--cache-dir", str(tmp_path / "cache")]
    for recording, out, want in ((root / rid, tmp_path / "sim_old", rid),
                                 (ccm / "train" / f"{GOOD:06d}", tmp_path / "sim_new",
                                  f"train/{GOOD:06d}")):  # fmt: skip
        assert main(["simulate", str(recording), "--estimates", "oracle", "--out", str(out),
                     *args]) == 0  # fmt: skip
        doc = json.loads((out / "scores.json").read_text())
        assert doc["recording_id"] == want and doc["source"] == "oracle"
        # the run log holds perception's stages and the imported properties
        ep = read_episode(out / "run.mcap")
        assert schema.CONTAINER_CENTROID.path in ep.channels
        events = ep.require(schema.EVENTS).values
        (imported,) = [e for e in events if e.name == "estimates_imported"]
        assert imported.detail["trajectories"] == "vision", imported
    capsys.readouterr()
    # an id the official annotation file does not know: one line, exit 2, nothing written
    bad = tmp_path / "sim_bad"
    assert main(["simulate", str(ccm / "train" / f"{UNANNOTATED:06d}"), "--estimator",
                 "oracle", "--out", str(bad)]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no annotation row for train/999999" in err[0], err
    assert "ccm_train_annotation.csv" in err[0]
    assert not bad.exists() or not any(bad.iterdir())  # nothing written


def test_container_never_found_is_said_logged_and_exits_2(tmp_path: Path, capsys) -> None:
    """Real-layout recording whose frames show no container (plain grey): the run says
    so in one warning line, logs ``container_not_found`` and the outcome with its reason,
    writes complete logs and scores, then exits 2 with one error line."""
    import json

    import numpy as np

    from replay import schema
    from replay.cli import main
    from replay.log import read_episode
    from tests.ccm_fixture import N_FRAMES, _write_video

    root = build_new_layout(tmp_path / "ccm")
    for view in (1, 2):
        _write_video(root / "train" / f"view{view}" / "rgb" / f"{GOOD:06d}.mp4",
                     [np.full((720, 1280, 3), 128, np.uint8) for _ in range(N_FRAMES)])
    out = tmp_path / "run"
    code = main(["run", str(root / "train" / f"{GOOD:06d}"), "--out", str(out),
                 "--no-progress"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("INFO:")]
    assert code == 2
    rid = f"train/{GOOD:06d}"
    assert any(ln == f"warning: {rid}: no container located in 3D in any of {N_FRAMES} "
               "frames (frames with a container per view: 0, 0): there is nothing to hand "
               "over" for ln in err), err
    errors = [ln for ln in err if "error:" in ln]
    assert errors == [f"handover run: error: {rid}: the handover cannot be simulated "
                      "(estimates: no frame with a valid container centroid); the logs in "
                      f"{out} record the outcome invalid_estimates"]
    doc = json.loads((out / "scores.json").read_text())
    assert doc["outcome"] == "invalid_estimates"
    assert doc["reason"] == "estimates: no frame with a valid container centroid"
    for path in (out / "run.mcap", out / "run.rrd"):
        events = read_episode(path).require(schema.EVENTS).values
        names = [e.name for e in events]
        assert "container_not_found" in names, path
        (final,) = [e for e in events if e.name == "outcome"]
        assert final.detail == {"outcome": "invalid_estimates",
                                "reason": "estimates: no frame with a valid container centroid"}
