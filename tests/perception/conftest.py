"""A tiny stereo recording built here (real PyAV encode, real CCM-style pickles).

The scene: a grey shape of revolution (the C1 cup profile) on a dark
background moving sideways over ``N_FRAMES`` frames in two calibrated views,
plus a ground-truth ``.npz`` with the true centroid and masks. Small frames
(320×240) keep encode/decode quick.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from perception.lode import look_at
from perception.silhouette import render_revolution_mask
from replay.calibration import CameraCalibration, from_extrinsics, write_ccm_pickle
from replay.dataset import GroundTruth, RecordingPaths
from replay.schema import FRAME_RATE_HZ

N_FRAMES = 12
W, H = 320, 240
K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])
PROFILE = np.array([[-0.0595, 0.0305], [0.0595, 0.049]])  # C1-like, centroid frame


def cameras() -> list[tuple[np.ndarray, np.ndarray]]:
    """Board → camera (R, t) of the two views."""
    out = []
    for az in (-0.6, 0.6):
        eye = np.array([0.8 * np.sin(az), -0.8 * np.cos(az), 0.35])
        out.append(look_at(eye, np.array([0.0, 0.0, 0.06])))
    return out


def centroids() -> np.ndarray:
    """True container centroid per frame (T, 3), m."""
    t = np.arange(N_FRAMES)
    return np.stack([0.004 * t - 0.02, np.zeros(N_FRAMES), np.full(N_FRAMES, 0.0595)], axis=1)


def write_video(path: Path, frames: list[np.ndarray], codec: str) -> None:
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as box:
        stream = box.add_stream(codec, rate=FRAME_RATE_HZ)
        stream.width, stream.height, stream.pix_fmt = W, H, "yuv420p"
        if codec == "libx264":
            stream.options = {"preset": "ultrafast", "crf": "18"}
        else:
            stream.options = {"preset": "12", "crf": "30"}
        for img in frames:
            for pkt in stream.encode(av.VideoFrame.from_ndarray(img, format="bgr24")):
                box.mux(pkt)
        for pkt in stream.encode():
            box.mux(pkt)


def make_recording(root: Path, codec: str = "libx264") -> RecordingPaths:
    """Write the tiny recording under ``root`` (old CCM layout) and return its paths."""
    rec = RecordingPaths(root, "C1", "s0_fi3_fu2_b0_l0")
    cams: list[CameraCalibration] = []
    for cam, (r, t) in zip((1, 2), cameras(), strict=True):
        write_ccm_pickle(rec.calibration(cam), K, r, t)
        cams.append(from_extrinsics(K, r, t, W, H))
    masks = np.zeros((N_FRAMES, 2, H, W), bool)
    for f, c in enumerate(centroids()):
        for v, cal in enumerate(cams):
            masks[f, v] = render_revolution_mask(PROFILE, c, cal)
    for v in range(2):
        frames = []
        for f in range(N_FRAMES):
            img = np.full((H, W, 3), 40, np.uint8)
            img[masks[f, v]] = (200, 190, 180)
            frames.append(img)
        write_video(rec.video(v + 1), frames, codec)
    pose = np.zeros((N_FRAMES, 7))
    pose[:, :3] = centroids()
    pose[:, 6] = 1.0
    hands = np.full((N_FRAMES, 2, 21, 3), np.nan)
    GroundTruth(
        container_pose=pose,
        jug_pose=np.tile([0.3, 0.0, 0.1, 0, 0, 0, 1.0], (N_FRAMES, 1)),
        hands_m=hands,
        hands_px=np.full((N_FRAMES, 2, 2, 21, 2), np.nan),
        hands_visible=np.zeros((N_FRAMES, 2, 2, 21), bool),
        container_masks=masks,
        jug_masks=np.zeros_like(masks),
        container_points_m=np.zeros((0, 3)),
        width_profile_m=PROFILE,
    ).save(rec.ground_truth)
    return rec


@pytest.fixture(scope="session")
def tiny_recording(tmp_path_factory: pytest.TempPathFactory) -> RecordingPaths:
    """The tiny H.264 recording (built once per session)."""
    return make_recording(tmp_path_factory.mktemp("tiny"))
