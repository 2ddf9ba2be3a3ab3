"""The committed sample set in recordings/: what its README promises is what it holds.

Regenerate with ``recordings/make_samples.sh`` if the generator changes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import binary_dilation

from replay.calibration import load_calibration
from replay.dataset import GroundTruth, read_annotations, resolve_recording
from sim.synth.samples import SAMPLE_FRAMES, SAMPLE_SIZE, SAMPLES

RECORDINGS = Path(__file__).resolve().parents[2] / "recordings"


def test_sample_set_is_small() -> None:
    total = sum(
        f.stat().st_size for name in SAMPLES for f in (RECORDINGS / name).rglob("*") if f.is_file()
    )
    assert total < 8e6, f"sample set is {total / 1e6:.1f} MB"  # recordings/ (with goldens) ≤ 20 MB


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_sample_holds_its_case(name: str) -> None:
    root = RECORDINGS / name
    rec = resolve_recording(root)  # a dataset root holding exactly one recording
    assert rec.recording_id == SAMPLES[name].recording_id
    (row,) = read_annotations(root)
    assert row["case"] == (SAMPLES[name].case if name == "demo" else name)
    assert (row["width_px"], row["height_px"], row["n_frames"]) == (*SAMPLE_SIZE, SAMPLE_FRAMES)
    gt = GroundTruth.load(rec.ground_truth)
    assert gt.n_frames == SAMPLE_FRAMES
    if SAMPLES[name].scenario == 1:  # frame 0: the container alone on the table
        for cam in (1, 2):
            cal = load_calibration(rec.calibration(cam))
            uv = np.round(cal.project(gt.container_points_m + gt.container_pose[0, :3])).astype(int)
            mask = binary_dilation(gt.container_masks[0, cam - 1])
            assert mask[uv[:, 1], uv[:, 0]].mean() >= 0.95
    if name == "jug_crossing":
        from sim.synth.writer import read_sidecar

        doc = read_sidecar(rec)
        assert doc is not None and doc["jug_occlusion_max"][0] >= 0.25  # view 1
        # and the jug's mask really covers where the container is in some frame of view 1
        view1 = gt.jug_masks[:, 0] & binary_dilation(gt.container_masks[:, 0], [[[1, 1, 1]]])
        assert view1.sum(axis=(1, 2)).max() > 20


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_sample_videos_are_h264_and_opencv_reads_every_frame(name: str) -> None:
    """The committed samples are what the field's tools read: OpenCV's VideoCapture gives
    all 210 frames of both views, the same pictures as PyAV's decode."""
    import av
    import cv2

    rec = resolve_recording(RECORDINGS / name)
    for cam in (1, 2):
        with av.open(str(rec.video(cam))) as box:
            assert box.streams.video[0].codec_context.name == "h264"
            ref = [f.to_ndarray(format="bgr24") for f in box.decode(video=0)]
        cap = cv2.VideoCapture(str(rec.video(cam)))
        seen = []
        while True:
            ok, img = cap.read()
            if not ok:
                break
            seen.append(img)
        cap.release()
        assert len(seen) == len(ref) == SAMPLE_FRAMES
        for i in (0, SAMPLE_FRAMES // 2, SAMPLE_FRAMES - 1):
            assert np.abs(seen[i].astype(int) - ref[i].astype(int)).mean() < 2.0
