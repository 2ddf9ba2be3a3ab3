"""The person's body beyond the hands: a seated torso, a head and two-link arms ending at
the wrists (pure numpy; world = board frame, table top z = 0, the person at -y).

The synthetic renderer (``sim.synth.scene``) draws this body around the scripted hands;
the simulator has no body but the hands, so it logs the same model as boxes
(:data:`replay.schema.SIM_PERSON`) around the hands it is posed from, for the viewers.

>>> import numpy as np
>>> from sim.hand_pose import open_pose
>>> hands = np.stack([open_pose("left", np.array([-0.1, -0.3, 0.1])),
...                   open_pose("right", np.array([0.1, -0.3, 0.1]))])
>>> body_boxes(hands).shape
(6, 10)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

SHOULDERS_M = {"left": (-0.19, -0.60, 0.34), "right": (0.19, -0.60, 0.34)}
FOREARM_M, UPPER_ARM_M = 0.25, 0.27
FOREARM_RADIUS_M, UPPER_ARM_RADIUS_M = 0.03, 0.036
TORSO_CENTRE_M = (0.0, -0.66, 0.05)
TORSO_HALF_M = (0.19, 0.11, 0.36)
HEAD_CENTRE_M = (0.0, -0.66, 0.56)
HEAD_RADIUS_M = 0.095
BODY_PARTS: tuple[str, ...] = (
    "torso", "head", "left_upper_arm", "left_forearm", "right_upper_arm", "right_forearm",
)  # fmt: skip
"""Rows of :func:`body_boxes` (and of ``replay.schema.SIM_PERSON``)."""


def quat_z_to(v: FloatArray) -> FloatArray:
    """Quaternion xyzw rotating +z onto the unit vector ``v``."""
    return np.array(_quat_z_to(float(v[0]), float(v[1]), float(v[2])))


def _quat_z_to(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    if z < -1.0 + 1e-9:
        return (1.0, 0.0, 0.0, 0.0)
    w = 1.0 + z  # axis z × v, w = 1 + cos
    n = math.sqrt(y * y + x * x + w * w)
    return (-y / n, x / n, 0.0, w / n)


def segment_pose(a: FloatArray, b: FloatArray) -> tuple[list[float], list[float]]:
    """Midpoint (m) and quaternion xyzw (+z along a → b) of the segment from ``a`` to ``b``."""
    d = b - a
    n = float(np.linalg.norm(d))
    q = quat_z_to(d / n) if n > 1e-9 else np.array([0.0, 0.0, 0.0, 1.0])
    return (0.5 * (a + b)).tolist(), q.tolist()


Vec = tuple[float, float, float]


def _sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _unit(a: Vec) -> Vec:
    n = max(math.sqrt(_dot(a, a)), 1e-9)
    return (a[0] / n, a[1] / n, a[2] / n)


def _arm(side: str, wrist: Vec, knuckles: Vec) -> tuple[Vec, Vec]:
    """Elbow and shoulder of the arm ending at ``wrist`` (plain floats: a few 3-vectors)."""
    back = _unit(_sub(wrist, knuckles))
    shoulder = SHOULDERS_M[side]
    to_wrist = _sub(wrist, shoulder)
    d = math.sqrt(_dot(to_wrist, to_wrist))
    dd = max(d, 1e-9)
    l1, l2 = UPPER_ARM_M, FOREARM_M + 0.03
    u = (to_wrist[0] / dd, to_wrist[1] / dd, to_wrist[2] / dd)
    a = (l1**2 - l2**2 + d**2) / (2 * dd)
    bend = math.sqrt(max(l1**2 - a**2, 0.0))
    sx = 1.0 if side == "right" else -1.0
    out: Vec = (sx + 0.3 * back[0], 0.3 * back[1], -1.2 + 0.3 * back[2])
    k = _dot(out, u)
    out = _unit((out[0] - u[0] * k, out[1] - u[1] * k, out[2] - u[2] * k))
    reach = min(a, l1)
    elbow = tuple(s + ui * reach + oi * bend for s, ui, oi in zip(shoulder, u, out, strict=True))
    return elbow, shoulder  # type: ignore[return-value]  # a 3-tuple by construction


def arm_points(side: str, hand_m: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Wrist, elbow and shoulder (world, m) of an arm ending at a hand's keypoints (21, 3):
    a two-link arm (upper arm UPPER_ARM_M, forearm FOREARM_M + 3 cm to the wrist) from the
    fixed shoulder, the elbow bending down and outwards (straight when out of reach)."""
    hand = np.asarray(hand_m, dtype=np.float64)
    wrist = hand[0].tolist()
    knuckles = hand[[5, 9, 13, 17]].mean(axis=0).tolist()
    elbow, shoulder = _arm(side, tuple(wrist), tuple(knuckles))  # type: ignore[arg-type]
    return np.array(wrist), np.array(elbow), np.array(shoulder, dtype=np.float64)


def _segment_box(a: Vec, b: Vec, radius_m: float) -> list[float]:
    """Box row (10,) around the segment a → b: centre, half sizes (r, r, |ab| / 2), xyzw."""
    d = _sub(b, a)
    n = math.sqrt(_dot(d, d))
    q = _quat_z_to(d[0] / n, d[1] / n, d[2] / n) if n > 1e-9 else (0.0, 0.0, 0.0, 1.0)
    centre = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]
    return [*centre, radius_m, radius_m, 0.5 * n, *q]


_NAN_ROW = [math.nan] * 10
_TORSO_ROW = [*TORSO_CENTRE_M, *TORSO_HALF_M, 0.0, 0.0, 0.0, 1.0]
_HEAD_ROW = [*HEAD_CENTRE_M, HEAD_RADIUS_M, HEAD_RADIUS_M, HEAD_RADIUS_M, 0.0, 0.0, 0.0, 1.0]


def body_boxes(hands_m: FloatArray) -> FloatArray:
    """The body as boxes (6, 10), rows :data:`BODY_PARTS`: centre x, y, z m, half sizes m,
    quaternion xyzw. ``hands_m`` (2, 21, 3) are the (left, right) keypoints the arms end at;
    an arm whose wrist or knuckles are unknown (NaN) is a NaN row pair."""
    rows = [_TORSO_ROW, _HEAD_ROW]
    for side, hand in zip(("left", "right"), np.asarray(hands_m, np.float64).tolist(),
                          strict=True):  # fmt: skip
        wrist = tuple(hand[0])
        knuckle = tuple(sum(hand[k][i] for k in (5, 9, 13, 17)) / 4 for i in range(3))
        if not all(map(math.isfinite, (*wrist, *knuckle))):  # NaN: a hand never seen
            rows += [_NAN_ROW, _NAN_ROW]
            continue
        elbow, shoulder = _arm(side, wrist, knuckle)  # type: ignore[arg-type]
        rows.append(_segment_box(shoulder, elbow, UPPER_ARM_RADIUS_M))
        rows.append(_segment_box(elbow, wrist, FOREARM_RADIUS_M))  # type: ignore[arg-type]
    return np.array(rows, dtype=np.float64)
