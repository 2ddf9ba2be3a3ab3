"""The safe grasp region of the paper (DESIGN §4), a pure function.

With the container centroid t (world), its shape points Q (container frame,
z up), both hands' keypoints H (world) and the estimated width w̃:

* Z  = {z : min Q_z + w_g/2 ≤ z ≤ max Q_z − w_g/2}            (heights the pads fit)
* Z̄  = {h_z : h_y > t_y − w̃/2 ∧ |h_x − t_x| < w̃}               (hand heights in the way)
* Z̃  = {z ∈ Z : z ≤ min Z̄ − r ∨ z ≥ max Z̄ + r},  r = (w_g + w_h)/2
* with two disjoint parts keep the largest; the region is the shape points
  with z in Z̃ that face the robot (world y ≥ t_y, the robot stands at +y);
* target g = [t_x, t_y, (max Z̃ + min Z̃)/2].

Heights are world z (t_z + Q_z: the container is treated as upright, as in
the paper). Z̃ is computed exactly as intervals (no sampling).

>>> import numpy as np
>>> q = np.array([[0.04, 0.0, z] for z in np.linspace(-0.06, 0.06, 13)])
>>> hand = np.tile([0.0, -0.03, 0.68], (21, 1))  # one hand at 0.68 m
>>> reg = safe_grasp_region(np.array([0.0, 0.0, 0.7]), q, [hand], width_m=0.08)
>>> round(reg.z_min_m, 3), round(reg.z_max_m, 3), reg.n_parts
(0.701, 0.749, 2)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from replay.arrays import finite_rows

FloatArray = NDArray[np.float64]

GRIPPER_WIDTH_M = 0.022  # w_g
HAND_WIDTH_M = 0.020  # w_h
MARGIN_M = 0.5 * (GRIPPER_WIDTH_M + HAND_WIDTH_M)  # r = 2.1 cm


@dataclasses.dataclass(frozen=True)
class SafeRegion:
    """Result of :func:`safe_grasp_region`.

    ``z_min_m``/``z_max_m``: the chosen interval of Z̃ (world z, NaN when
    there is no region); ``n_parts``: number of non-empty disjoint parts of
    Z̃ (0, 1 or 2); ``target_m`` (3,) g in world coordinates (NaN when none);
    ``points_m`` (N, 3) region points in world coordinates; ``hand_z_m``
    (2,) min and max of Z̄ (NaN when no keypoint is in the way);
    ``parts_m`` every non-empty part as (z_lo, z_hi), bottom first.
    """

    z_min_m: float
    z_max_m: float
    n_parts: int
    target_m: FloatArray
    points_m: FloatArray
    hand_z_m: FloatArray
    parts_m: tuple[tuple[float, float], ...]

    @property
    def exists(self) -> bool:
        """True when there is a region to grasp."""
        return self.n_parts > 0

    @property
    def part_index(self) -> int:
        """Which part was chosen, counted from the bottom (-1 when none)."""
        for i, part in enumerate(self.parts_m):
            if part == (self.z_min_m, self.z_max_m):
                return i
        return -1


def safe_grasp_region(
    centroid_m: FloatArray,
    shape_points_m: FloatArray,
    hands_m: Sequence[FloatArray],
    width_m: float,
    gripper_width_m: float = GRIPPER_WIDTH_M,
    margin_m: float = MARGIN_M,
) -> SafeRegion:
    """The safe grasp region of one frame (DESIGN §4); all lengths in metres.

    ``centroid_m`` (3,) t, world; ``shape_points_m`` (N, 3) Q, container
    frame; ``hands_m`` keypoint arrays (K, 3) per hand, world, NaN rows
    ignored; ``width_m`` w̃ the estimated container width. An empty shape or
    a NaN centroid gives no region.
    """
    t = np.asarray(centroid_m, dtype=np.float64)
    q = np.asarray(shape_points_m, dtype=np.float64).reshape(-1, 3)
    nan3 = np.full(3, np.nan)
    none = SafeRegion(np.nan, np.nan, 0, nan3, np.zeros((0, 3)), np.full(2, np.nan), ())
    q = finite_rows(q)
    if q.shape[0] == 0 or not np.all(np.isfinite(t)) or not np.isfinite(width_m):
        return none
    z_lo = t[2] + float(q[:, 2].min()) + gripper_width_m / 2
    z_hi = t[2] + float(q[:, 2].max()) - gripper_width_m / 2
    if z_hi < z_lo:
        return none
    keypoints = [np.asarray(h, dtype=np.float64).reshape(-1, 3) for h in hands_m]
    h = np.concatenate(keypoints) if keypoints else np.zeros((0, 3))
    h = finite_rows(h)
    in_way = (h[:, 1] > t[1] - width_m / 2) & (np.abs(h[:, 0] - t[0]) < width_m)
    zbar = h[in_way, 2]
    if zbar.size == 0:
        parts = [(z_lo, z_hi)]
        hand_z = np.full(2, np.nan)
    else:
        lo_hand, hi_hand = float(zbar.min()), float(zbar.max())
        hand_z = np.array([lo_hand, hi_hand])
        parts = []
        below = (z_lo, min(z_hi, lo_hand - margin_m))
        above = (max(z_lo, hi_hand + margin_m), z_hi)
        for part in (below, above):
            if part[1] >= part[0]:
                parts.append(part)
    if not parts:
        return dataclasses.replace(none, hand_z_m=hand_z)
    # Keep the largest part; on a tie the upper one (deterministic).
    chosen = max(reversed(parts), key=lambda p: p[1] - p[0])
    world = q + t
    sel = (world[:, 2] >= chosen[0]) & (world[:, 2] <= chosen[1]) & (world[:, 1] >= t[1])
    target = np.array([t[0], t[1], 0.5 * (chosen[0] + chosen[1])])
    return SafeRegion(
        float(chosen[0]), float(chosen[1]), len(parts), target, world[sel], hand_z, tuple(parts)
    )


def width_at_height(
    z_m: float, centroid_m: FloatArray, shape_points_m: FloatArray, profile_m: FloatArray
) -> float:
    """Estimated container diameter at world height ``z_m``, m.

    From the width profile (rows z_m, radius_m in the container frame) when
    it has rows, else from the shape points within 6 mm of that height
    (largest horizontal distance from the axis); NaN when neither helps.
    """
    zc = z_m - float(centroid_m[2])
    prof = np.asarray(profile_m, dtype=np.float64).reshape(-1, 2)
    prof = prof[np.all(np.isfinite(prof), axis=1)]
    if prof.shape[0] >= 2:
        order = np.argsort(prof[:, 0])
        return float(2.0 * np.interp(zc, prof[order, 0], prof[order, 1]))
    q = np.asarray(shape_points_m, dtype=np.float64).reshape(-1, 3)
    near = q[np.abs(q[:, 2] - zc) < 0.006]
    if near.shape[0] == 0:
        return np.nan
    axis = q[:, :2].mean(axis=0)
    return float(2.0 * np.linalg.norm(near[:, :2] - axis, axis=1).max())


def graspable_interval(
    z_min_m: float, z_max_m: float, centroid_m: FloatArray, shape_points_m: FloatArray,
    profile_m: FloatArray, max_width_m: float, step_m: float = 0.001,
) -> tuple[float, float] | None:  # fmt: skip
    """The longest sub-interval of [z_min_m, z_max_m] (world z, m) where the estimated width
    fits between the open pads (≤ ``max_width_m``), sampled every ``step_m``; None if none.

    Not part of the paper's region: the controller uses it to aim at the part of the safe
    region a gripper of finite stroke can actually close on (a wide cup's rim).
    """
    if not (np.isfinite(z_min_m) and np.isfinite(z_max_m)) or z_max_m < z_min_m:
        return None
    n = max(int(round((z_max_m - z_min_m) / step_m)) + 1, 1)
    zs = np.linspace(z_min_m, z_max_m, n)
    ok = np.array(
        [width_at_height(float(z), centroid_m, shape_points_m, profile_m) <= max_width_m
         for z in zs]
    )  # fmt: skip
    best: tuple[int, int] | None = None
    start = None
    for i, good in enumerate([*ok.tolist(), False]):
        if good and start is None:
            start = i
        elif not good and start is not None:
            if best is None or i - 1 - start > best[1] - best[0]:
                best = (start, i - 1)
            start = None
    if best is None:
        return None
    return float(zs[best[0]]), float(zs[best[1]])
