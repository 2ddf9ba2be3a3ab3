"""The person's replayed trajectory: estimates made usable per frame (pure functions).

NaN or missing frames hold the last valid pose (before the first valid one:
the first valid one); after the recording ends the last poses are held for
``hold_s`` seconds (DESIGN §4).

>>> import numpy as np
>>> c = np.array([[0.0, 0, 0], [np.nan, np.nan, np.nan], [1.0, 0, 0]])
>>> hold_last_valid(c)[:, 0].tolist()
[0.0, 0.0, 1.0]
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from replay.estimates import Estimates

FloatArray = NDArray[np.float64]


def hold_last_valid(values: FloatArray) -> FloatArray:
    """Forward-fill rows (first axis = frames) that contain any NaN with the last valid row;
    leading invalid rows take the first valid one. All-NaN input is returned unchanged."""
    v = np.asarray(values, dtype=np.float64)
    if v.shape[0] == 0:
        return v.copy()
    flat = v.reshape(v.shape[0], -1)
    ok = np.all(np.isfinite(flat), axis=1)
    if not ok.any():
        return v.copy()
    idx = np.where(ok, np.arange(v.shape[0]), -1)
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = int(np.argmax(ok))
    filled: FloatArray = v[idx]  # fancy indexing: a new array
    return filled


def hold_keypoints(hands_m: FloatArray) -> FloatArray:
    """Per hand and keypoint, forward-fill NaN frames of (T, 2, 21, 3) keypoints; a hand never
    seen stays NaN."""
    h = np.asarray(hands_m, dtype=np.float64)
    out = h.copy()
    for side in range(h.shape[1]):
        for k in range(h.shape[2]):
            out[:, side, k] = hold_last_valid(h[:, side, k])
    return out


@dataclasses.dataclass(frozen=True)
class PersonTrack:
    """Per simulated frame (T_rec + hold): container centroid (T, 3) m, orientation (T, 4)
    xyzw, hands (T, 2, 21, 3) m; ``n_recording_frames`` frames come from the recording;
    ``valid`` (T,) True where the recording had a valid centroid itself."""

    centroid_m: FloatArray
    orientation_xyzw: FloatArray
    hands_m: FloatArray
    n_recording_frames: int
    valid: NDArray[np.bool_]

    @property
    def n_frames(self) -> int:
        """Frames to simulate with the person present."""
        return int(self.centroid_m.shape[0])

    @property
    def usable(self) -> bool:
        """False when no frame has a valid centroid (nothing to hand over)."""
        return bool(self.valid.any())


def person_track(est: Estimates, hold_s: float = 2.0) -> PersonTrack:
    """The track of the person from the estimates, with NaN frames held and ``hold_s`` seconds
    of the last poses appended."""
    n_hold = int(round(hold_s * est.frame_rate_hz))
    valid = np.all(np.isfinite(est.centroid_m), axis=1)
    centroid = hold_last_valid(est.centroid_m)
    quat = np.asarray(est.orientation_xyzw, dtype=np.float64).copy()
    norms = np.linalg.norm(quat, axis=1)
    bad = ~np.isfinite(norms) | (norms < 1e-6)
    quat[bad] = np.nan
    quat = hold_last_valid(quat)
    quat[~np.all(np.isfinite(quat), axis=1)] = [0.0, 0.0, 0.0, 1.0]
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    hands = hold_keypoints(est.hands_m)
    if est.n_frames and n_hold > 0:
        centroid = np.concatenate([centroid, np.repeat(centroid[-1:], n_hold, 0)])
        quat = np.concatenate([quat, np.repeat(quat[-1:], n_hold, 0)])
        hands = np.concatenate([hands, np.repeat(hands[-1:], n_hold, 0)])
        valid = np.concatenate([valid, np.repeat(valid[-1:], n_hold)])
    return PersonTrack(centroid, quat, hands, est.n_frames, valid)
