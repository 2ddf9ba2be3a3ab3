"""Where a run's 2D hand keypoints come from: OpenPose files, the synthetic detector, the
real detector, or none (``--hands``).

``auto`` picks OpenPose JSON when the recording has it, the synthetic detector model on a
recording made by our generator (it has ground-truth hand projections), else the real
detector (:mod:`perception.mediapipe_hands`, run frame by frame by the perception runner).
"""

from __future__ import annotations

import zlib

import numpy as np
from numpy.typing import NDArray

from perception.hands import read_openpose_dir, synthetic_detections
from perception.recording import Recording
from replay.errors import InputError
from replay.schema import N_HAND_KEYPOINTS

FloatArray = NDArray[np.float64]

def recording_rng(recording_id: str, seed: int) -> np.random.Generator:
    """The run's generator: seeded by ``seed`` and the recording id (stable across runs)."""
    return np.random.default_rng([seed, zlib.crc32(recording_id.encode())])


HAND_SOURCES = ("auto", "openpose", "mediapipe", "synthetic", "none")


def hand_source(rec: Recording, mode: str) -> str:
    """Where a run's 2D hand keypoints come from: ``mode`` itself, or for ``"auto"``
    OpenPose JSON when the recording has it, the synthetic detector model on a recording
    made by our generator (it has ground-truth hand projections), else the real detector
    (``"mediapipe"``)."""
    if mode not in HAND_SOURCES:
        raise InputError(f"--hands {mode}: not one of {', '.join(HAND_SOURCES)}")
    if mode != "auto":
        return mode
    if all(d is not None for d in rec.keypoint_dirs):
        return "openpose"
    if rec.is_render:
        return "synthetic"
    return "mediapipe"


def keypoints_2d(rec: Recording, mode: str, seed: int, n: int) -> tuple[FloatArray, str]:
    """2D hand keypoints (T, 2 views, 2 hands, 21, 3) of the first ``n`` frames in px, and
    where they came from (``mode`` as for :func:`hand_source`; ``seed`` for the synthetic
    detector's noise). For the
    real detector (``"mediapipe"``) the array comes back empty: the runner fills it frame
    by frame from the images."""
    empty = np.full((n, 2, 2, N_HAND_KEYPOINTS, 3), np.nan)
    empty[..., 2] = 0.0
    mode = hand_source(rec, mode)
    if mode == "openpose":
        if not all(d is not None for d in rec.keypoint_dirs):
            raise InputError(f"{rec.recording_id}: --hands openpose needs OpenPose JSON "
                             "folders beside the videos")  # fmt: skip
        views = [read_openpose_dir(d, n) for d in rec.keypoint_dirs if d is not None]
        return np.stack(views, axis=1), "openpose"
    if mode == "synthetic":
        gt = rec.ground_truth(masks=False)
        if gt is None:
            raise InputError(f"{rec.recording_id}: --hands synthetic needs a ground-truth "
                             "file (our synthetic recordings)")  # fmt: skip
        det = synthetic_detections(
            gt.hands_px[:n], gt.hands_visible[:n], recording_rng(rec.recording_id, seed)
        )
        out = empty.copy()
        out[: len(det)] = det
        return out, "synthetic"
    return empty, mode
