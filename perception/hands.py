"""Hand keypoints: OpenPose JSON readers, a synthetic detector model, 3D and hand frames.

Layout: 21 OpenPose hand keypoints per hand (``replay.schema.HAND_KEYPOINT_NAMES``),
hands ordered (left, right). 2D keypoints are (x_px, y_px, confidence), NaN
position and 0 confidence where not detected.

Readers
-------
* :func:`read_openpose_dir`: one OpenPose JSON per frame (sorted by name), each
  ``{"people": [{"hand_left_keypoints_2d": [x, y, c] * 21, "hand_right_keypoints_2d": ...}]}``;
  the person with the highest total hand confidence is used.
* :func:`read_keypoints_3d`: pre-triangulated 3D keypoints, either a folder of
  per-frame JSON files with ``hand_left_keypoints_3d``/``hand_right_keypoints_3d``
  (21 × (x, y, z) or 21 × (x, y, z, c), metres, world frame) or one JSON file
  ``{"frames": [{"left": [[x, y, z] * 21], "right": ...}, ...]}``.

Synthetic detector model (:func:`synthetic_detections`)
-------------------------------------------------------
For synthetic recordings, stands in for OpenPose by corrupting the true 2D
projections (``GroundTruth.hands_px``/``hands_visible``), per view, hand and
keypoint, with a seeded ``np.random.Generator``:

* a keypoint occluded in that view is dropped (NaN, confidence 0);
* a visible one is dropped with probability ``p_drop`` (0.05), and a whole
  hand in a view is missed with probability ``p_miss_hand`` (0.02);
* detected keypoints get isotropic Gaussian pixel noise ``sigma_px`` (2 px),
  with heavier tails: with probability ``p_outlier`` (0.02) the error is
  drawn with ``outlier_px`` (25 px) instead;
* confidence = clip(0.95 − 0.1·|error|/sigma_px + N(0, 0.05), 0.05, 1).

>>> import numpy as np
>>> kp = np.zeros((1, 2, 2, 21, 2)); vis = np.ones((1, 2, 2, 21), bool)
>>> det = synthetic_detections(kp, vis, np.random.default_rng(0))
>>> det.shape
(1, 2, 2, 21, 3)
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from perception.kalman import FilterConfig, PointFilterBank
from perception.triangulation import triangulate
from replay.errors import InputError
from replay.schema import N_HAND_KEYPOINTS

FloatArray = NDArray[np.float64]
SIDE_KEYS = ("left", "right")
WRIST, INDEX_MCP, MIDDLE_MCP, RING_MCP, LITTLE_MCP = 0, 5, 9, 13, 17
PALM = (WRIST, INDEX_MCP, MIDDLE_MCP, RING_MCP, LITTLE_MCP)


def _hand_array(values: object, per_point: tuple[int, ...], where: str) -> FloatArray:
    arr = np.asarray(values if values is not None else [], dtype=np.float64).ravel()
    for k in per_point:
        if arr.size == N_HAND_KEYPOINTS * k:
            return arr.reshape(N_HAND_KEYPOINTS, k)
    if arr.size == 0:
        return np.full((N_HAND_KEYPOINTS, per_point[0]), np.nan)
    raise InputError(f"{where}: expected 21 × {per_point} values, got {arr.size}")


def parse_openpose_frame(doc: dict[str, object], where: str = "openpose") -> FloatArray:
    """One OpenPose frame → (2, 21, 3) x_px, y_px, confidence (NaN/0 where undetected)."""
    out = np.full((2, N_HAND_KEYPOINTS, 3), np.nan)
    out[..., 2] = 0.0
    people = doc.get("people") or []
    if not isinstance(people, list):
        raise InputError(f"{where}: 'people' is not a list")
    best, best_score = None, -1.0
    for person in people:
        hands = [_hand_array(person.get(f"hand_{s}_keypoints_2d"), (3,), where) for s in SIDE_KEYS]
        score = float(sum(np.nansum(h[:, 2]) for h in hands))
        if score > best_score:
            best, best_score = hands, score
    if best is not None:
        for i, h in enumerate(best):
            ok = h[:, 2] > 0
            out[i, ok] = h[ok]
    return out


def read_openpose_dir(folder: Path, n_frames: int | None = None) -> FloatArray:
    """Per-frame OpenPose JSON files of one view → (T, 2, 21, 3)."""
    folder = Path(folder)
    files = sorted(folder.glob("*.json"))
    if not files:
        raise InputError(f"{folder}: no OpenPose JSON files")
    frames = []
    for f in files:
        try:
            doc = json.loads(f.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"{f}: not an OpenPose JSON ({exc})") from None
        frames.append(parse_openpose_frame(doc, str(f)))
    out = np.stack(frames)
    if n_frames is not None:
        out = _fit_length(out, n_frames)
    return out


def _fit_length(a: FloatArray, n: int) -> FloatArray:
    if len(a) >= n:
        return a[:n]
    pad = np.full((n - len(a), *a.shape[1:]), np.nan)
    return np.concatenate([a, pad])


def read_keypoints_3d(path: Path, n_frames: int | None = None) -> FloatArray:
    """Pre-triangulated keypoints (folder of per-frame JSON or one JSON) → (T, 2, 21, 3) m."""
    path = Path(path)
    frames: list[FloatArray] = []
    try:
        if path.is_dir():
            for f in sorted(path.glob("*.json")):
                doc = json.loads(f.read_text())
                people = doc.get("people") or [{}]
                person = people[0]
                frames.append(
                    np.stack(
                        [
                            _hand_array(person.get(f"hand_{s}_keypoints_3d"), (3, 4), str(f))[:, :3]
                            for s in SIDE_KEYS
                        ]
                    )
                )
        else:
            doc = json.loads(path.read_text())
            for i, fr in enumerate(doc["frames"]):
                frames.append(
                    np.stack(
                        [
                            _hand_array(fr.get(s), (3, 4), f"{path} frame {i}")[:, :3]
                            for s in SIDE_KEYS
                        ]
                    )
                )
    except (OSError, json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        raise InputError(f"{path}: not a 3D keypoint JSON ({exc})") from None
    if not frames:
        raise InputError(f"{path}: no 3D keypoint frames")
    out = np.stack(frames)
    if n_frames is not None:
        out = _fit_length(out, n_frames)
    return out


@dataclasses.dataclass(frozen=True)
class DetectorModel:
    """Parameters of the synthetic keypoint detector (see the module docstring)."""

    sigma_px: float = 2.0
    p_drop: float = 0.05
    p_miss_hand: float = 0.02
    p_outlier: float = 0.02
    outlier_px: float = 25.0


def synthetic_detections(
    hands_px: FloatArray,
    hands_visible: NDArray[np.bool_],
    rng: np.random.Generator,
    model: DetectorModel | None = None,
) -> FloatArray:
    """Corrupt true projections (T, V, 2, 21, 2) with the detector model → (T, V, 2, 21, 3)."""
    m = model or DetectorModel()
    px = np.asarray(hands_px, dtype=np.float64)
    vis = np.asarray(hands_visible, bool) & np.isfinite(px).all(-1)
    shape = vis.shape
    sigma = np.where(rng.random(shape) < m.p_outlier, m.outlier_px, m.sigma_px)
    err = rng.normal(0.0, 1.0, (*shape, 2)) * sigma[..., None]
    keep = vis & (rng.random(shape) >= m.p_drop)
    keep &= (rng.random(shape[:-1]) >= m.p_miss_hand)[..., None]
    size = np.linalg.norm(err, axis=-1)
    jitter = rng.normal(0.0, 0.05, shape)
    conf = np.clip(0.95 - 0.1 * size / max(m.sigma_px, 1e-9) + jitter, 0.05, 1.0)
    out = np.full((*shape, 3), np.nan)
    out[..., :2] = np.where(keep[..., None], px + err, np.nan)
    out[..., 2] = np.where(keep, conf, 0.0)
    return out


def triangulate_hands(
    kp1: FloatArray,
    kp2: FloatArray,
    p1: FloatArray,
    p2: FloatArray,
    min_confidence: float = 0.2,
    gate_px: float = 15.0,
) -> FloatArray:
    """Triangulate 2D keypoints of both views (..., 21, 3) → 3D (..., 21, 3) m (NaN = miss)."""
    a = np.asarray(kp1, dtype=np.float64)
    b = np.asarray(kp2, dtype=np.float64)
    uv1 = np.where((a[..., 2:3] >= min_confidence), a[..., :2], np.nan)
    uv2 = np.where((b[..., 2:3] >= min_confidence), b[..., :2], np.nan)
    return triangulate(p1, p2, uv1, uv2, gate_px=gate_px)


HAND_FILTER = FilterConfig(max_jump_m=0.1, reinit_after=3, max_coast=2)
"""Keypoints move fast and drop out often: tighter jump gate, short coasting."""


def filter_hands(raw_m: FloatArray, config: FilterConfig | None = None) -> FloatArray:
    """Kalman-filter 3D keypoints (T, 2, 21, 3) m frame by frame (one bank of 42 filters,
    :data:`HAND_FILTER` by default)."""
    raw = np.asarray(raw_m, dtype=np.float64)
    t = raw.shape[0]
    bank = PointFilterBank(2 * N_HAND_KEYPOINTS, config or HAND_FILTER)
    out = np.empty_like(raw)
    for i in range(t):
        f, _ = bank.update(raw[i].reshape(-1, 3))
        out[i] = f.reshape(2, N_HAND_KEYPOINTS, 3)
    return out


def hand_frames(keypoints_m: FloatArray, side: str) -> tuple[FloatArray, FloatArray]:
    """Hand rigid frames from keypoints (..., 21, 3) m of one side.

    Returns (palm centre (..., 3) m, rotation (..., 3, 3) whose columns are
    right, up, direction): direction = wrist → middle MCP; right = little →
    index MCP for a right hand (index → little for a left one) made orthogonal
    to the direction; up = direction × right (the back of the hand). NaN when
    a palm keypoint is missing.
    """
    k = np.asarray(keypoints_m, dtype=np.float64)
    centre = k[..., PALM, :].mean(axis=-2)
    direction = k[..., MIDDLE_MCP, :] - k[..., WRIST, :]
    across = k[..., INDEX_MCP, :] - k[..., LITTLE_MCP, :]
    if side == "left":
        across = -across
    with np.errstate(invalid="ignore", divide="ignore"):
        direction = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
        right = across - np.sum(across * direction, axis=-1, keepdims=True) * direction
        right = right / np.linalg.norm(right, axis=-1, keepdims=True)
    up = np.cross(direction, right)
    rot = np.stack([right, up, direction], axis=-1)
    return centre, rot


def quaternion_from_matrix(rot: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3) → unit quaternions (..., 4) xyzw, w ≥ 0 (NaN → NaN)."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(rot, dtype=np.float64)
    flat = r.reshape(-1, 3, 3)
    out = np.full((flat.shape[0], 4), np.nan)
    ok = np.isfinite(flat).all(axis=(1, 2))
    if ok.any():
        q = Rotation.from_matrix(flat[ok]).as_quat()
        q *= np.where(q[:, 3:4] < 0, -1.0, 1.0)
        out[ok] = q
    return out.reshape(*r.shape[:-2], 4)


def hand_poses(keypoints_m: FloatArray) -> FloatArray:
    """Poses (T, 2, 7) x, y, z m + quaternion xyzw of both hands from (T, 2, 21, 3)."""
    k = np.asarray(keypoints_m, dtype=np.float64)
    out = np.full((*k.shape[:-2], 7), np.nan)
    for i, side in enumerate(SIDE_KEYS):
        centre, rot = hand_frames(k[:, i], side)
        out[:, i, :3] = centre
        out[:, i, 3:] = quaternion_from_matrix(rot)
    return out


def holding_hand(
    centroid_m: FloatArray, hands_m: FloatArray, holding_distance_m: float = 0.15
) -> NDArray[np.int64]:
    """Which hand holds the container per frame: (T,) 0 left, 1 right, −1 none.

    The hand whose palm centre (wrist and finger bases, m) is nearest to the container
    centroid (T, 3) m, when within ``holding_distance_m``; hands (T, 2, 21, 3) m.
    """
    c = np.asarray(centroid_m, dtype=np.float64)
    palms = np.asarray(hands_m, dtype=np.float64)[:, :, PALM, :].mean(axis=2)  # (T, 2, 3)
    d = np.linalg.norm(palms - c[:, None, :], axis=-1)
    d = np.where(np.isfinite(d), d, np.inf)
    best = np.argmin(d, axis=1)
    near = d[np.arange(len(d)), best] < holding_distance_m
    return np.where(near, best, -1).astype(np.int64)


def handover_start_frame(
    centroid_m: FloatArray,
    holder: NDArray[np.int64],
    towards: FloatArray | None = None,
    min_move_m: float = 0.05,
    window: int = 30,
    min_step_m: float = 0.002,
) -> int:
    """The frame the handover starts: the first frame f where the container is held
    (``holder`` ≥ 0), moves along ``towards`` (unit vector, default world +y: towards the
    robot) by more than ``min_step_m`` to the next frame, and goes on to move at least
    ``min_move_m`` along it within ``window`` frames while still held; −1 if never."""
    c = np.asarray(centroid_m, dtype=np.float64)
    u = np.array([0.0, 1.0, 0.0]) if towards is None else np.asarray(towards, np.float64)
    along = c @ (u / np.linalg.norm(u))
    held = np.asarray(holder) >= 0
    for f in np.flatnonzero(held[:-1] & np.isfinite(along[:-1])):
        if not along[f + 1] - along[f] > min_step_m:
            continue
        seg_held = held[f : f + window + 1]
        n = len(seg_held) if seg_held.all() else int(np.argmin(seg_held))
        ahead = along[f : f + n]
        if np.isfinite(ahead).any() and np.nanmax(ahead) - along[f] >= min_move_m:
            return int(f)
    return -1
