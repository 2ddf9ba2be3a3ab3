"""Forward kinematics, Jacobian and damped-least-squares IK of our UR5 + gripper (pure numpy).

From the same DH parameters as the URDF (``sim.robot_model.UR5_DH``); the
tool centre point sits ``TCP_OFFSET_M`` along the flange z axis. IK is local
(it starts from the current joints), so the arm stays in its configuration
branch (elbow up, wrist over the tool) — PyBullet's IK with null-space rest
poses tends to jump to the wrist-under branch, which drives the wrist into
the table at delivery height.

>>> import numpy as np
>>> q = np.array([0.1, -1.2, 1.5, -1.9, -1.6, 0.3])
>>> base = base_transform((0.0, 0.6, 0.0))
>>> t = fk(q, base)
>>> q2, err = ik(t[:3, 3], t[:3, :3], q + 0.05, base, iterations=20, tol_m=1e-9)
>>> bool(err < 1e-6)
True
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sim.portable_linalg import cholesky_rows, solve_cholesky_rows
from sim.robot_model import TCP_OFFSET_M, UR5_DH, UR5_JOINT_LIMIT_RAD

FloatArray = NDArray[np.float64]


def base_transform(position_m: tuple[float, float, float] | FloatArray, yaw_rad: float = math.pi / 2
                   ) -> FloatArray:  # fmt: skip
    """World-from-base 4×4 transform of the robot (mounted upright, rotated by ``yaw_rad``)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = np.asarray(position_m, dtype=np.float64)
    return t


def _const(d: float, a: float, alpha: float) -> FloatArray:
    """Tz(d) Tx(a) Rx(alpha): the constant part of a DH transform."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array([[1.0, 0, 0, a], [0, ca, -sa, 0], [0, sa, ca, d], [0, 0, 0, 1.0]])


_CONST = [_const(d, a, alpha) for d, a, alpha in UR5_DH]
_TCP = np.eye(4)
_TCP[2, 3] = TCP_OFFSET_M
_CONST_ROWS = [c.tolist() for c in _CONST]
_TCP_ROWS = _TCP.tolist()

Rows = list[list[float]]
"""A small matrix as rows of Python floats (the IK's working form)."""


def _times(m: Rows, c: Rows) -> Rows:
    """``m @ c`` of two 4×4 matrices in Python floats, each entry summed from 0.0 over
    k = 0…3 in order: the rounding of :func:`sim.portable_linalg.matmul` (NumPy's short
    reductions), bit for bit, at a third of its cost."""
    (c00, c01, c02, c03), (c10, c11, c12, c13), (c20, c21, c22, c23), (c30, c31, c32, c33) = c
    return [[0.0 + a0 * c00 + a1 * c10 + a2 * c20 + a3 * c30,
             0.0 + a0 * c01 + a1 * c11 + a2 * c21 + a3 * c31,
             0.0 + a0 * c02 + a1 * c12 + a2 * c22 + a3 * c32,
             0.0 + a0 * c03 + a1 * c13 + a2 * c23 + a3 * c33]
            for a0, a1, a2, a3 in m]  # fmt: skip


def _frame_rows(q: list[float], base: Rows) -> list[Rows]:
    """:func:`frames` as rows of Python floats."""
    out = [base]
    t = base
    for qi, const in zip(q, _CONST_ROWS, strict=True):
        c, s = math.cos(qi), math.sin(qi)
        ns = -s  # t @ Rz(qi): only the first two columns change
        t = _times([[0.0 + r[0] * c + r[1] * s, 0.0 + r[0] * ns + r[1] * c, r[2], r[3]]
                    for r in t], const)  # fmt: skip
        out.append(t)
    out.append(_times(t, _TCP_ROWS))
    return out


def frames(q: FloatArray, base: FloatArray) -> list[FloatArray]:
    """World transforms of the DH frames 0 (base) … 6 (flange) and the TCP (8 matrices)."""
    rows = _frame_rows(np.asarray(q, dtype=np.float64).tolist(),
                       np.asarray(base, dtype=np.float64).tolist())  # fmt: skip
    return [np.array(f, dtype=np.float64) for f in rows]


def fk(q: FloatArray, base: FloatArray) -> FloatArray:
    """World-from-TCP 4×4 transform at joint angles ``q`` (6,) rad."""
    return frames(q, base)[-1]


def jacobian(q: FloatArray, base: FloatArray) -> FloatArray:
    """Geometric Jacobian (6, 6) of the TCP: rows linear (m/rad) then angular velocity."""
    fr = _frame_rows(np.asarray(q, dtype=np.float64).tolist(),
                     np.asarray(base, dtype=np.float64).tolist())  # fmt: skip
    return np.array(_jacobian_rows(fr), dtype=np.float64)


def _jacobian_rows(fr: list[Rows]) -> Rows:
    """:func:`jacobian` (6 rows of 6) from the :func:`_frame_rows` of the joint angles."""
    px, py, pz = fr[-1][0][3], fr[-1][1][3], fr[-1][2][3]
    rows: Rows = [[], [], [], [], [], []]
    for f in fr[:6]:
        zx, zy, zz = f[0][2], f[1][2], f[2][2]
        rx, ry, rz = px - f[0][3], py - f[1][3], pz - f[2][3]
        for row, v in zip(rows, (zy * rz - zz * ry, zz * rx - zx * rz, zx * ry - zy * rx,
                                 zx, zy, zz), strict=True):  # fmt: skip
            row.append(v)
    return rows


def _sum(terms: list[float]) -> float:
    """Σ from 0.0 in index order (NumPy's rounding of a short row, see portable_linalg)."""
    acc = 0.0
    for v in terms:
        acc += v
    return acc


def _dot(a: list[float] | tuple[float, ...], b: list[float] | tuple[float, ...]) -> float:
    """Σ a_k b_k from 0.0 in index order (:func:`_sum` of the products)."""
    acc = 0.0
    for x, y in zip(a, b):  # noqa: B905 - equal lengths by construction, the hot loop
        acc += x * y
    return acc


def _norm(v: list[float]) -> float:
    return math.sqrt(_dot(v, v))


def _rot_error_rows(r_target: Rows, r: Rows) -> list[float]:
    """Axis-angle vector (3 floats) rotating ``r`` onto ``r_target`` (world frame), in
    Python floats (``r`` may be a 4×4 transform's rows)."""
    rows = [r[j][:3] for j in range(3)]
    e = [[_dot(ti, rj) for rj in rows] for ti in r_target]
    angle = math.acos(max(-1.0, min(1.0, (_sum([e[0][0], e[1][1], e[2][2]]) - 1.0) / 2.0)))
    if angle < 1e-9:
        return [0.0, 0.0, 0.0]
    axis = [e[2][1] - e[1][2], e[0][2] - e[2][0], e[1][0] - e[0][1]]
    n = _norm(axis)
    if n < 1e-9:  # 180°: any perpendicular axis
        m = np.array(e)
        w, v = np.linalg.eigh(m + m.T)
        return [float(x) * angle for x in v[:, int(np.argmax(w))]]
    return [a / n * angle for a in axis]


def _times_vector(m: Rows | list[tuple[float, ...]], v: list[float]) -> list[float]:
    """``m @ v`` in Python floats, summed as :func:`_sum` (``mᵀ @ v``: pass ``zip(*m)``'s
    rows; the products ``m[k][i] v[k]`` are the same, IEEE products commute)."""
    return [_dot(row, v) for row in m]


def ik(
    position_m: FloatArray, rotation: FloatArray, q0: FloatArray, base: FloatArray,
    iterations: int = 8, damping: float = 0.02, max_step_rad: float = 0.3, tol_m: float = 2e-5,
    rest: FloatArray | None = None, rest_gain: float = 0.05,
) -> tuple[FloatArray, float]:  # fmt: skip
    """Damped-least-squares IK from ``q0``: joint angles (6,) rad within ±2π putting the TCP at
    ``position_m`` with ``rotation`` (3×3), and the remaining position error (m). With ``rest``
    the redundancy left by the damping is used to stay near that posture (elbow up).

    Worked in Python floats with NumPy's order of every sum (the 6×6 arrays cost more in
    NumPy calls than in arithmetic); the result is the array form's to the last bit."""
    q = np.asarray(q0, dtype=np.float64).tolist()
    target = np.asarray(position_m, dtype=np.float64).tolist()
    rot = np.asarray(rotation, dtype=np.float64).tolist()
    base_rows = np.asarray(base, dtype=np.float64).tolist()
    rest_q = None if rest is None else np.asarray(rest, dtype=np.float64).tolist()
    lim = UR5_JOINT_LIMIT_RAD
    d2 = damping**2
    err_pos = math.inf
    for it in range(iterations):
        fr = _frame_rows(q, base_rows)  # the TCP pose and the Jacobian from one pass down the chain
        t = fr[-1]
        e = [target[i] - t[i][3] for i in range(3)]
        e += [0.5 * v for v in _rot_error_rows(rot, t)]
        err_pos = _norm(e[:3])
        if err_pos < tol_m and _norm(e[3:]) < 10 * tol_m:
            return np.array(q), err_pos  # the TCP error of these very angles
        jac = _jacobian_rows(fr)
        jac_t = list(zip(*jac, strict=True))
        # dq = Jᵀ (J Jᵀ + λ²I)⁻¹ e, by Cholesky (see sim.portable_linalg); J Jᵀ is
        # symmetric to the last bit (the same products, summed in the same order)
        gram = [[0.0] * 6 for _ in range(6)]
        for i, ji in enumerate(jac):
            gram[i][i] = _dot(ji, ji) + d2
            for j in range(i + 1, 6):
                gram[i][j] = gram[j][i] = _dot(ji, jac[j]) + 0.0
        lower = cholesky_rows(gram)
        dq = _times_vector(jac_t, solve_cholesky_rows(lower, e))
        if rest_q is not None and it == 0:  # pull towards the rest posture in the null space
            v = [rest_gain * (r - x) for r, x in zip(rest_q, q, strict=True)]
            w = _times_vector(jac_t, solve_cholesky_rows(lower, _times_vector(jac, v)))
            dq = [d + (a - b) for d, a, b in zip(dq, v, w, strict=True)]
        n = max(abs(d) for d in dq)
        if n > max_step_rad:
            scale = max_step_rad / n
            dq = [d * scale for d in dq]
        q = [min(max(x + d, -lim), lim) for x, d in zip(q, dq, strict=True)]
    t = _frame_rows(q, base_rows)[-1]
    return np.array(q), _norm([target[i] - t[i][3] for i in range(3)])
