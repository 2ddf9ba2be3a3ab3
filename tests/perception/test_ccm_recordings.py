"""Real CCM folders as they come: both layouts, the official annotation file, real
calibration pickles; and the bad inputs (missing view, views of different lengths, no
annotation row). The dataset is built at test time by :mod:`tests.ccm_fixture` from our
synthetic frames, the real pickles and real annotation rows (skips without ../shared)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from perception.recording import iter_frames, open_recording
from replay.calibration import load_calibration
from replay.dataset import RecordingPaths
from replay.errors import InputError
from tests.ccm_fixture import (
    CALIBRATION,
    GOOD,
    MISSING_VIEW2,
    N_FRAMES,
    SHORT_VIEW2,
    build_new_layout,
    build_old_layout,
)


@pytest.fixture(scope="module")
def ccm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The real-layout dataset (:func:`tests.ccm_fixture.build_new_layout`), once here."""
    return build_new_layout(tmp_path_factory.mktemp("ccm"))


def test_new_layout_recording_with_official_annotation(ccm: Path) -> None:
    rec = open_recording(ccm / "train" / f"{GOOD:06d}")
    assert rec.recording_id == f"train/{GOOD:06d}"
    assert rec.codec == "h264" and (rec.width_px, rec.height_px) == (1280, 720)
    assert rec.n_frames == N_FRAMES and rec.warnings == ()
    row = rec.annotation
    assert row is not None and rec.container_id == row["container_id"] == "C5"
    assert row["height_m"] == 0.136 and row["mass_kg"] == 0.134 and row["filling_type"] == "none"
    assert rec.ground_truth() is None  # real data: no per-frame ground truth
    for v in (1, 2):  # the real pickles, read safely
        real = load_calibration(CALIBRATION / f"c{v}_calib.pickle")
        np.testing.assert_array_equal(rec.calibrations[v - 1].k, real.k)
        np.testing.assert_array_equal(rec.calibrations[v - 1].world_from_camera,
                                      real.world_from_camera)
    # any file of the recording names it too
    assert open_recording(ccm / "train/view2/rgb" / f"{GOOD:06d}.mp4").recording_id == \
        rec.recording_id
    frames = list(iter_frames(rec))
    assert len(frames) == N_FRAMES and frames[0][1].shape == (720, 1280, 3)


def test_old_layout_annotated_by_the_official_file(tmp_path: Path) -> None:
    root, rid = build_old_layout(tmp_path / "old")
    rec = open_recording(root / rid)
    assert rec.recording_id == rid and rec.annotation is not None
    assert rec.annotation["ccm_recording_id"] == f"train/{GOOD:06d}"
    assert rec.annotation["container_id"] == rec.container_id == "C5"
    assert rec.warnings == ()
    real = load_calibration(CALIBRATION / "c2_calib.pickle")  # <container>/calib/c2_calib.pickle
    np.testing.assert_array_equal(rec.calibrations[1].k, real.k)


def test_missing_view_stops_with_one_line_and_writes_nothing(ccm: Path, tmp_path: Path,
                                                              capsys) -> None:  # fmt: skip
    from replay.cli import main

    with pytest.raises(InputError, match=r"view2/rgb/000041.mp4: view 2 video not found"):
        open_recording(ccm / "train" / f"{MISSING_VIEW2:06d}")
    out = tmp_path / "out"
    assert main(["perceive", str(ccm / "train" / f"{MISSING_VIEW2:06d}"), "--out", str(out),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "view 2 video not found" in err[0] and "Traceback" not in err[0]
    assert not out.exists() or not any(out.iterdir())


def test_views_of_different_lengths_warn_and_log_a_named_event(ccm: Path, tmp_path: Path,
                                                                capsys) -> None:  # fmt: skip
    from perception.perceive import PerceptionConfig
    from perception.perceive_log import perceive_to_dir
    from replay.log import read_episode

    rec = open_recording(ccm / "train" / f"{SHORT_VIEW2:06d}")
    assert rec.frames_per_view == (N_FRAMES, N_FRAMES - 2) and rec.n_frames == N_FRAMES - 2
    (warning,) = rec.warnings
    assert warning.startswith("views_differ_in_length: ") and \
        "view 1 has 10, view 2 has 8: using the first 8 frames of both (2 dropped)" in warning
    res, _ = perceive_to_dir(rec.videos[0], tmp_path / "p", PerceptionConfig(max_frames=3),
                             formats=("mcap",), progress=False)  # fmt: skip
    assert "view 2 has 8: using the first 8 frames of both" in capsys.readouterr().err
    ep = read_episode(tmp_path / "p" / "perception.mcap")
    names = [e.name for e in ep.channels["events"].values]
    assert "views_differ_in_length" in names


def test_real_footage_gets_the_real_footage_segmenter_and_refinement(
        ccm: Path, tiny_recording: RecordingPaths) -> None:
    """A real CCM folder (no ground truth) is perceived with the segmenter and refinement
    measured best on real frames, our renders keep the renders-only ones, and what the
    user sets is kept; the choice is recorded with the estimates."""
    from perception.container_masks import MaskSettings, footage_defaults
    from perception.perceive import PerceptionConfig, perceive
    from perception.segmentation import DEFAULT_WEIGHTS, REAL_FOOTAGE_WEIGHTS
    real = open_recording(ccm / "train" / f"{GOOD:06d}")
    render = open_recording(tiny_recording.video(1))
    assert footage_defaults(real) == (REAL_FOOTAGE_WEIGHTS, "auto")
    assert footage_defaults(render) == (DEFAULT_WEIGHTS, "none")
    assert REAL_FOOTAGE_WEIGHTS.is_file()
    chosen = MaskSettings.of(PerceptionConfig()).for_footage(real)
    assert (chosen.segmentation_weights, chosen.mask_refine) == (str(REAL_FOOTAGE_WEIGHTS),
                                                                 "auto")
    mine = MaskSettings.of(PerceptionConfig(mask_refine="none", segmentation_weights="w.pt"))
    assert mine.for_footage(real) == mine

    extra = perceive(real, PerceptionConfig(max_frames=3, hands="none")).estimates.extra
    assert (extra["segmentation_weights"], extra["mask_refine"]) == (
        "segmentation_mixed2.pt", "auto")
    extra = perceive(render, PerceptionConfig(max_frames=3)).estimates.extra
    assert (extra["segmentation_weights"], extra["mask_refine"]) == ("segmentation.pt", "none")
