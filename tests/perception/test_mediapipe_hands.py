"""The real hand detector: model files, the models on real CCM frames, tracking, sides.

Model-dependent tests skip when the model files are absent (``make install`` caches
them); the real-frame tests also skip without ``../shared/corsmal``.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from perception import hand_geometry as hg
from perception.hand_eval import keypoint_errors_px, load_labels, match_hands
from perception.hand_models import (
    MODEL_FILES,
    extract_models,
    model_dir,
    model_path,
    models_present,
)
from perception.hands import handover_start_frame, holding_hand
from perception.lode import look_at
from perception.mediapipe_hands import Hand2D, assign_sides
from replay.calibration import from_extrinsics
from replay.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
FRAMES = ROOT.parent / "shared" / "corsmal" / "real" / "frames"
LABELS = ROOT / "benchmarks" / "labels" / "real_hands.json"
needs_models = pytest.mark.skipif(
    not models_present(), reason=f"hand model files absent from {model_dir()}: run make install"
)
needs_frames = pytest.mark.skipif(not FRAMES.is_dir(), reason="../shared/corsmal absent")


def test_model_file_missing_or_corrupt_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"palm_detection_full.tflite: hand model file missing; "
                       r"run `make install`"):  # fmt: skip
        model_path("palm_detection_full.tflite", tmp_path)
    (tmp_path / "palm_detection_full.tflite").write_bytes(b"not a model")
    with pytest.raises(InputError, match=r"wrong sha256 .*make install"):
        model_path("palm_detection_full.tflite", tmp_path)


@pytest.mark.parametrize("wheel", ["missing.whl", "junk.whl"])
def test_a_wheel_missing_or_no_zip_is_one_line(wheel: str, tmp_path: Path) -> None:
    (tmp_path / "junk.whl").write_bytes(b"not a zip")
    with pytest.raises(InputError, match=rf"{wheel}: cannot read the wheel .*leave --wheel out"):
        extract_models(tmp_path / wheel, tmp_path / "models")
    assert not (tmp_path / "models").exists()


def test_perceive_without_models_exits_2_with_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A recording with no keypoint files and no ground truth needs the real detector."""
    from replay.cli import main
    from tests.perception.conftest import make_recording

    rec = make_recording(tmp_path / "ds")
    rec.ground_truth.unlink()
    monkeypatch.setenv("HANDOVER_MODEL_DIR", str(tmp_path / "nomodels"))
    code = main(["perceive", str(tmp_path / "ds"), "--out", str(tmp_path / "out"),
                 "--no-log", "--no-progress"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [ln for ln in err.strip().splitlines() if not ln.startswith("warning: ")]
    assert len(lines) == 1 and "palm_detection_full.tflite: hand model file missing" in lines[0]
    assert "make install" in lines[0] and "Traceback" not in err
    assert not (tmp_path / "out" / "estimates.npz").exists()


@needs_models
def test_cached_models_match_pinned_checksums() -> None:
    for name, (_, sha) in MODEL_FILES.items():
        assert hashlib.sha256(model_path(name).read_bytes()).hexdigest() == sha


def _hand(p_right: float, kp: np.ndarray) -> Hand2D:
    full = np.zeros((21, 3))
    full[:, :2] = kp
    return Hand2D(full, 0.9, p_right, hg.HandRoi(0, 0, 1, 0), True)


def _two_views() -> tuple[np.ndarray, np.ndarray]:
    k = np.array([[900.0, 0, 640], [0, 900, 360], [0, 0, 1]])
    cams = [from_extrinsics(k, *look_at(np.array([x, -1.2, 0.4]), np.array([0, 0, 0.1])))
            for x in (-0.5, 0.5)]  # fmt: skip
    return cams[0].projection, cams[1].projection


def _hand_3d(x: float) -> np.ndarray:
    kp = np.zeros((21, 3))
    for f in range(5):
        for j in range(4):
            kp[1 + 4 * f + j] = [0.02 * (f - 2), 0.0, 0.03 + 0.02 * j]
    return kp + [x, 0.0, 0.1]


def test_assign_sides_pairs_views_by_geometry_and_votes_handedness() -> None:
    from perception.triangulation import project

    p1, p2 = _two_views()
    left3d, right3d = _hand_3d(0.2), _hand_3d(-0.2)  # the person's left is at +x here
    v1 = [_hand(0.3, project(p1, left3d)[0]), _hand(0.9, project(p1, right3d)[0])]
    # view 2 lists them in the other order and is unsure of one: geometry pairs them,
    # the summed log-odds decide (0.3 & 0.6 → left), the other hand takes the other side
    v2 = [_hand(0.8, project(p2, right3d)[0]), _hand(0.6, project(p2, left3d)[0])]
    out = assign_sides(v1, v2, p1, p2)
    np.testing.assert_allclose(out[0, 0, :, :2], v1[0].keypoints_px[:, :2])
    np.testing.assert_allclose(out[1, 0, :, :2], v2[1].keypoints_px[:, :2])
    np.testing.assert_allclose(out[0, 1, :, :2], v1[1].keypoints_px[:, :2])
    np.testing.assert_allclose(out[1, 1, :, :2], v2[0].keypoints_px[:, :2])
    assert (out[..., 2] == 0.9).all()
    # two hands both called right in one view: the less sure one becomes left
    one = assign_sides([_hand(0.99, v1[1].keypoints_px[:, :2]),
                        _hand(0.7, v1[0].keypoints_px[:, :2])], [], p1, p2)  # fmt: skip
    np.testing.assert_allclose(one[0, 1, :, :2], v1[1].keypoints_px[:, :2])
    np.testing.assert_allclose(one[0, 0, :, :2], v1[0].keypoints_px[:, :2])
    assert np.isnan(one[1, :, :, 0]).all() and (one[1, ..., 2] == 0).all()
    empty = assign_sides([], [], p1, p2)
    assert np.isnan(empty[..., :2]).all()


def test_holding_hand_and_handover_start() -> None:
    t = 60
    cen = np.zeros((t, 3))
    cen[30:, 1] = np.linspace(0, 0.3, 30)  # moves towards the robot (+y) from frame 30
    hands = np.full((t, 2, 21, 3), np.nan)
    hands[:, 0] = cen[:, None, :] + [0.3, 0, 0]  # left hand far away
    hands[20:, 1] = cen[20:, None, :] + [0.05, 0, 0]  # right hand takes it at frame 20
    holder = holding_hand(cen, hands, 0.15)
    assert (holder[:20] == -1).all() and (holder[20:] == 1).all()
    assert handover_start_frame(cen, holder) == 30  # held from 20, moves from 30
    assert handover_start_frame(cen, np.full(t, -1)) == -1


@needs_models
@needs_frames
def test_detector_finds_the_labelled_hands_in_real_frames() -> None:
    """Every clearly visible labelled hand is found, on the right side, near its labels."""
    import cv2

    from perception.mediapipe_hands import HandModels, HandTracker

    models = HandModels()
    labels = load_labels(LABELS)
    n_clear = 0
    for name, labs in labels.items():
        img = cv2.imread(str(FRAMES / name))
        tr = HandTracker(models)
        tr.step(img)
        hands = tr.step(img)  # one tracking step re-crops from the landmarks
        match = match_hands(labs, [h.keypoints_px for h in hands])
        assert len(hands) - sum(j >= 0 for j in match) == 0, f"{name}: a false positive"
        for lab, j in zip(labs, match, strict=True):
            if lab.visibility != "clear":
                continue
            n_clear += 1
            assert j >= 0, f"{name}: the {lab.side} hand is not found"
            assert (hands[j].p_right > 0.5) == (lab.side == "right"), f"{name}: side"
            errs = keypoint_errors_px(lab, hands[j].keypoints_px)
            assert all(e < 30 for e in errs.values()), f"{name} {lab.side}: {errs}"
    assert n_clear == 7


@needs_models
@needs_frames
def test_tracking_follows_a_moving_hand_without_new_palm_searches() -> None:
    import cv2

    from perception.mediapipe_hands import HandModels, HandTracker

    img = cv2.imread(str(FRAMES / "ccm_s2.png"))
    models = HandModels()
    tr, twin = HandTracker(models), HandTracker(models)
    first = tr.step(img)
    twin.step(img)
    assert len(first) == 2 and tr.palm_runs == 1
    for k in range(1, 4):  # the image slides 6 px right per frame
        m = np.float32([[1, 0, 6 * k], [0, 1, 0]])
        moved = cv2.warpAffine(img, m, (img.shape[1], img.shape[0]))
        hands = tr.step(moved)
        again = twin.step(moved)  # deterministic: a second tracker gives the same bits
        assert len(hands) == 2
        for a, b in zip(hands, again, strict=True):
            np.testing.assert_array_equal(a.keypoints_px, b.keypoints_px)
            assert (a.presence, a.p_right) == (b.presence, b.p_right)
    assert tr.palm_runs == 1  # both hands tracked: the palm model never ran again
    shift = np.mean([h.keypoints_px[0, 0] for h in hands]) - np.mean(
        [h.keypoints_px[0, 0] for h in first])  # fmt: skip
    assert math.isclose(shift, 18, abs_tol=6)


@needs_models
def test_hands_never_found_is_a_warning_and_an_event(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A recording without hands (the tiny one: a cup on a plain background) runs to the
    end with the real detector, warns on the terminal and logs ``hands_not_found``."""
    from replay.cli import main
    from tests.perception.conftest import make_recording

    make_recording(tmp_path / "ds")
    code = main(["perceive", str(tmp_path / "ds"), "--out", str(tmp_path / "out"),
                 "--no-progress", "--hands", "mediapipe"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 0, err
    assert "warning: C1/s0_fi3_fu2_b0_l0: no hand found in 3D in any of 12 frames" in err
    from replay import schema
    from replay.log import read_episode

    ep = read_episode(tmp_path / "out" / "perception.mcap")
    events = ep.require(schema.EVENTS).values
    found = [e for e in events if e.name == "hands_not_found"]
    assert len(found) == 1 and found[0].level == "warn"
    assert found[0].detail["frames_with_hands_per_view"] == [0, 0]


@needs_models
@needs_frames
def test_batched_landmarks_are_the_single_runs_bit_for_bit() -> None:
    """The stereo detector runs the tracked hands of both views in one batch: the same
    landmarks, presence and handedness as one model run per crop, and the same tracks."""
    import cv2

    from perception.mediapipe_hands import HandModels, HandTracker

    models = HandModels()
    imgs = [cv2.imread(str(FRAMES / n)) for n in ("ccm_s2.png", "ccm_s3.png")]
    rois = []
    for img in imgs:
        tr = HandTracker(models)
        tr.step(img)
        rois += [(img, r) for r in tr.track_rois()]
    assert len(rois) == 4  # two hands per frame
    batch = models.landmarks_batch(rois)
    for (img, roi), (kp, pres, pr) in zip(rois, batch, strict=True):
        one_kp, one_pres, one_pr = models.landmarks(img, roi)
        np.testing.assert_array_equal(kp, one_kp)
        assert (pres, pr) == (one_pres, one_pr)
    # a tracker fed the batch results ends where one running its own crops does
    a, b = HandTracker(models), HandTracker(models)
    a.step(imgs[0])
    b.step(imgs[0])
    fed = a.step(imgs[0], models.landmarks_batch([(imgs[0], r) for r in a.track_rois()]))
    own = b.step(imgs[0])
    for x, y in zip(fed, own, strict=True):
        np.testing.assert_array_equal(x.keypoints_px, y.keypoints_px)
        assert (x.presence, x.p_right) == (y.presence, y.p_right)
