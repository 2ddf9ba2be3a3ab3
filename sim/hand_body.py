"""A PyBullet hand built from 21 keypoints and re-posed from new keypoints each frame.

The hand is kinematic (DESIGN §7b: far cheaper than constrained dynamic parts):
one mass-0 capsule per bone of ``schema.HAND_SKELETON`` (a phalanx or a
metacarpal between two consecutive keypoints) plus a palm box, each a
separate body reset to its pose every frame. Dynamic bodies (the robot)
collide with them and receive contact forces; the hands' own collision
group/mask decide what they touch (the simulator lets them touch only the
robot).

Capsule lengths and the palm size are fixed when the hand is built (from the
keypoints given then); re-posing places each capsule at its bone's midpoint
along the bone's direction, so a bone that changes length between frames keeps
its built length.

>>> import pybullet as p
>>> from sim.hand_pose import grip_pose
>>> cid = p.connect(p.DIRECT)
>>> hand = HandBody.build(cid, grip_pose("left", (0, 0), 0.04, 0.7))
>>> len(hand.body_ids)
21
>>> p.disconnect(cid)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from replay.schema import HAND_SKELETON
from sim.portable_linalg import dot, matmul

FloatArray = NDArray[np.float64]

BONE_RADIUS_M = 0.008
PALM_THICKNESS_M = 0.025
PALM_KEYPOINTS = (0, 1, 5, 9, 13, 17)
DEFAULT_RGBA = (0.93, 0.75, 0.62, 1.0)
_BONE_A = np.array([a for a, _ in HAND_SKELETON])
_BONE_B = np.array([b for _, b in HAND_SKELETON])


def same_values(a: FloatArray, b: FloatArray) -> bool:
    """``np.array_equal(a, b, equal_nan=True)`` for float64 arrays of one shape, with a fast
    path for identical bytes (a held pose: the common case)."""
    if a.tobytes() == b.tobytes():
        return True
    if a.shape != b.shape:
        return False
    differ = a != b  # NaN differs from everything, itself included
    return not differ.any() or bool(np.isnan(a[differ]).all() and np.isnan(b[differ]).all())


def bone_poses(keypoints_m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per bone of HAND_SKELETON: midpoint (B, 3) m, quaternion xyzw (B, 4) with +z along the
    bone, and length (B,) m. Bones with a NaN end get NaN rows. Keypoints (..., 21, 3) of
    several frames give (..., B, ·) at once, each frame's rows the same to the last bit."""
    kp = np.asarray(keypoints_m, dtype=np.float64)
    va, vb = kp[..., _BONE_A, :], kp[..., _BONE_B, :]
    seg = vb - va
    length = np.sqrt(np.einsum("...ij,...ij->...i", seg, seg))
    mid = 0.5 * (va + vb)
    v = seg / np.maximum(length, 1e-12)[..., None]
    # quaternion rotating +z onto v: axis z x v = (-v_y, v_x, 0), w = 1 + v_z (normalised)
    quat = np.stack([-v[..., 1], v[..., 0], np.zeros(v.shape[:-1]), 1.0 + v[..., 2]], axis=-1)
    flip = quat[..., 3] < 1e-9  # v = -z: half turn about x
    quat[flip] = [1.0, 0.0, 0.0, 0.0]
    short = length <= 1e-9
    quat[short] = [0.0, 0.0, 0.0, 1.0]
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    bad = ~(np.all(np.isfinite(va), axis=-1) & np.all(np.isfinite(vb), axis=-1))
    mid[bad], quat[bad], length[bad] = np.nan, np.nan, np.nan
    return mid, quat, length


def palm_pose(keypoints_m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Palm box: centre (3,) m, quaternion xyzw (4,), half extents (3,) m.

    Box frame: x from the little knuckle to the index knuckle, y from the
    wrist to the knuckles (orthogonalised), z the palm normal. NaN when any
    palm keypoint is missing.
    """
    kp = np.asarray(keypoints_m, dtype=np.float64)[list(PALM_KEYPOINTS)]
    if not np.all(np.isfinite(kp)):
        return np.full(3, np.nan), np.full(4, np.nan), np.full(3, np.nan)
    wrist, index_k, little_k = kp[0], kp[2], kp[5]
    x = index_k - little_k
    x /= max(float(np.linalg.norm(x)), 1e-9)
    y = 0.5 * (index_k + little_k) - wrist
    y -= x * dot(x, y)
    y /= max(float(np.linalg.norm(y)), 1e-9)
    # x × y, as np.cross computes it (each component a*b - c*d, rounded the same)
    z = np.array([x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2],
                  x[0] * y[1] - x[1] * y[0]])  # fmt: skip
    rot = np.stack([x, y, z], axis=1)
    mean = kp.mean(axis=0)
    local = matmul(kp - mean, rot)
    lo, hi = local.min(axis=0), local.max(axis=0)
    centre = mean + matmul(rot, 0.5 * (lo + hi))
    half = np.maximum(0.5 * (hi - lo), 0.004)
    half[2] = 0.5 * PALM_THICKNESS_M
    return centre, _quat_from_matrix(rot), half


def palm_poses(keypoints_m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`palm_pose` of every frame of a track (T, 21, 3) at once: centres (T, 3) m,
    quaternions xyzw (T, 4), half extents (T, 3) m, each frame's rows the same to the last
    bit as :func:`palm_pose` gives (the same element-wise operations and short sums in the
    same order; the quaternion is taken per frame); NaN rows where a palm keypoint is
    missing."""
    kp = np.asarray(keypoints_m, dtype=np.float64)[:, list(PALM_KEYPOINTS)]
    n = kp.shape[0]
    centre, quat, half = np.full((n, 3), np.nan), np.full((n, 4), np.nan), np.full((n, 3), np.nan)
    ok = np.all(np.isfinite(kp.reshape(n, -1)), axis=1)
    if not ok.any():
        return centre, quat, half
    k = kp[ok]
    wrist, index_k, little_k = k[:, 0], k[:, 2], k[:, 5]
    add = np.add.reduce
    x = index_k - little_k
    x = x / np.maximum(np.sqrt(add(x * x, axis=1)), 1e-9)[:, None]
    y = 0.5 * (index_k + little_k) - wrist
    y = y - x * add(x * y, axis=1)[:, None]
    y = y / np.maximum(np.sqrt(add(y * y, axis=1)), 1e-9)[:, None]
    z = np.stack([x[:, 1] * y[:, 2] - x[:, 2] * y[:, 1], x[:, 2] * y[:, 0] - x[:, 0] * y[:, 2],
                  x[:, 0] * y[:, 1] - x[:, 1] * y[:, 0]], axis=1)  # fmt: skip
    rot = np.stack([x, y, z], axis=2)  # (m, 3, 3), columns x, y, z
    mean = k.mean(axis=1)
    local = add((k - mean[:, None, :])[:, :, :, None] * rot[:, None, :, :], axis=2)
    lo, hi = local.min(axis=1), local.max(axis=1)
    centre[ok] = mean + add(rot * (0.5 * (lo + hi))[:, None, :], axis=2)
    h = np.maximum(0.5 * (hi - lo), 0.004)
    h[:, 2] = 0.5 * PALM_THICKNESS_M
    half[ok] = h
    quat[ok] = np.array([_quat_from_matrix(r) for r in rot])
    return centre, quat, half


def _quat_from_matrix(m: FloatArray) -> FloatArray:
    """Quaternion xyzw of a rotation matrix (Shepperd's method)."""
    tr = float(np.trace(m))
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = s / 4
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    out = np.asarray(q, dtype=np.float64)
    return out / np.linalg.norm(out)


@dataclasses.dataclass
class HandBody:
    """The PyBullet bodies of one hand: ``bone_ids`` (one per bone) and ``palm_id``."""

    client: int
    bone_ids: list[int]
    palm_id: int
    bone_lengths_m: FloatArray
    _last: FloatArray | None = None
    _reach: FloatArray | None = None
    _reach_from: tuple[FloatArray, tuple[FloatArray, FloatArray, FloatArray]] | None = None

    @property
    def bone_reach_m(self) -> FloatArray | None:
        """Per bone, an upper bound of the distance from the palm box's centre to any point
        of the bone, plus 1 cm (for pruning closest-point queries: the robot is at least the
        palm's distance minus this from the bone, the centre being a point of the palm);
        None without a palm. Computed when asked for (a branch's prefix re-poses the hands
        without asking)."""
        if self._reach_from is not None:
            mid, (centre, _, _) = self._reach_from
            self._reach_from = None
            self._reach = None
            if np.all(np.isfinite(centre)):
                half_len = 0.5 * self.bone_lengths_m + BONE_RADIUS_M + 0.01
                reach = np.linalg.norm(mid - centre, axis=1) + half_len
                self._reach = np.where(np.isfinite(reach), reach, np.inf)
        return self._reach

    @property
    def body_ids(self) -> list[int]:
        """Every body of the hand (bones, then the palm)."""
        return [*self.bone_ids, self.palm_id]

    @classmethod
    def build(
        cls,
        client: int,
        keypoints_m: FloatArray,
        bone_radius_m: float = BONE_RADIUS_M,
        collision_group: int = -1,
        collision_mask: int = -1,
        rgba: tuple[float, float, float, float] = DEFAULT_RGBA,
        visual: bool = True,
    ) -> HandBody:
        """Create the hand's bodies in ``client`` posed at ``keypoints_m`` (21, 3) m.

        Missing (NaN) bones get a nominal 3 cm capsule parked until a valid pose
        arrives. ``collision_group``/``collision_mask`` (-1 = leave PyBullet's
        default) are applied to every body.
        """
        mid, quat, length = bone_poses(keypoints_m)
        lengths = np.where(np.isfinite(length), np.maximum(length - 2 * bone_radius_m, 1e-3), 0.03)
        bone_ids = []
        for i in range(len(HAND_SKELETON)):
            col = p.createCollisionShape(
                p.GEOM_CAPSULE, radius=bone_radius_m, height=float(lengths[i]),
                physicsClientId=client,
            )  # fmt: skip
            vis = (
                p.createVisualShape(
                    p.GEOM_CAPSULE, radius=bone_radius_m, length=float(lengths[i]),
                    rgbaColor=rgba, physicsClientId=client,
                )  # fmt: skip
                if visual
                else -1
            )
            pos = mid[i] if np.all(np.isfinite(mid[i])) else np.array([0.0, 0.0, -10.0 - i])
            q = quat[i] if np.all(np.isfinite(quat[i])) else np.array([0.0, 0.0, 0.0, 1.0])
            bone_ids.append(
                p.createMultiBody(0.0, col, vis, pos.tolist(), q.tolist(), physicsClientId=client)
            )
        centre, q, half = palm_pose(keypoints_m)
        if not np.all(np.isfinite(centre)):
            centre, q = np.array([0.0, 0.0, -9.0]), np.array([0.0, 0.0, 0.0, 1.0])
            half = np.array([0.04, 0.045, 0.5 * PALM_THICKNESS_M])
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=client)
        vis = (
            p.createVisualShape(
                p.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=rgba, physicsClientId=client
            )
            if visual
            else -1
        )
        palm_id = p.createMultiBody(
            0.0, col, vis, centre.tolist(), q.tolist(), physicsClientId=client
        )
        hand = cls(client, bone_ids, palm_id, lengths)
        hand._last = np.asarray(keypoints_m, dtype=np.float64).copy()
        hand._update_reach(mid, palm_pose(hand._last))
        if collision_group != -1 or collision_mask != -1:
            for body in hand.body_ids:
                p.setCollisionFilterGroupMask(
                    body, -1, collision_group, collision_mask, physicsClientId=client
                )
        return hand

    def pose(self, keypoints_m: FloatArray,
             bones: tuple[FloatArray, FloatArray] | None = None,
             palm: tuple[FloatArray, FloatArray, FloatArray] | None = None) -> None:  # fmt: skip
        """Reset every part to the pose given by ``keypoints_m`` (21, 3) m; parts whose
        keypoints are NaN keep their previous pose. ``bones``: the midpoints and quaternions
        :func:`bone_poses` gives for these keypoints, ``palm`` what :func:`palm_pose` gives,
        when computed already (for a whole track at once: :func:`palm_poses`)."""
        kp = np.asarray(keypoints_m, dtype=np.float64)
        if self._last is not None and same_values(kp, self._last):
            return
        self._last = kp.copy()
        mid, quat = bones if bones is not None else bone_poses(kp)[:2]
        if palm is None:
            palm = palm_pose(kp)
        self._update_reach(mid, palm)
        finite: list[bool] = np.all(np.isfinite(mid), axis=1).tolist()  # type: ignore[assignment]
        client = self.client
        for body, ok, pos, orn in zip(self.bone_ids, finite, mid.tolist(), quat.tolist(),
                                      strict=True):  # fmt: skip
            if ok:
                p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=client)
        centre, q, _ = palm
        if np.all(np.isfinite(centre)):
            p.resetBasePositionAndOrientation(
                self.palm_id, centre.tolist(), q.tolist(), physicsClientId=self.client
            )

    def _update_reach(self, mid: FloatArray,
                      palm: tuple[FloatArray, FloatArray, FloatArray]) -> None:  # fmt: skip
        self._reach_from = (mid, palm)  # bone_reach_m computes it when asked for

    def remove(self) -> None:
        """Delete the hand's bodies from the simulation."""
        for body in self.body_ids:
            p.removeBody(body, physicsClientId=self.client)
