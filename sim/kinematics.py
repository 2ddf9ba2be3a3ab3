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

from sim.portable_linalg import matmul, norm, solve_spd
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


def frames(q: FloatArray, base: FloatArray) -> list[FloatArray]:
    """World transforms of the DH frames 0 (base) … 6 (flange) and the TCP (8 matrices)."""
    out = [base]
    t = base
    for qi, const in zip(q, _CONST, strict=True):
        c, s = math.cos(float(qi)), math.sin(float(qi))
        rz = matmul(t[:, :2], np.array([[c, -s], [s, c]]))  # t @ Rz(qi), first two columns
        t = matmul(np.concatenate([rz, t[:, 2:]], axis=1), const)
        out.append(t)
    out.append(matmul(t, _TCP))
    return out


def fk(q: FloatArray, base: FloatArray) -> FloatArray:
    """World-from-TCP 4×4 transform at joint angles ``q`` (6,) rad."""
    return frames(q, base)[-1]


def jacobian(q: FloatArray, base: FloatArray) -> FloatArray:
    """Geometric Jacobian (6, 6) of the TCP: rows linear (m/rad) then angular velocity."""
    return _jacobian(frames(q, base))


def _jacobian(fr: list[FloatArray]) -> FloatArray:
    """:func:`jacobian` from the :func:`frames` of the joint angles."""
    p_tcp = fr[-1][:3, 3]
    z = np.stack([f[:3, 2] for f in fr[:6]])
    r = p_tcp - np.stack([f[:3, 3] for f in fr[:6]])
    jac = np.empty((6, 6))
    jac[0] = z[:, 1] * r[:, 2] - z[:, 2] * r[:, 1]
    jac[1] = z[:, 2] * r[:, 0] - z[:, 0] * r[:, 2]
    jac[2] = z[:, 0] * r[:, 1] - z[:, 1] * r[:, 0]
    jac[3:] = z.T
    return jac


def _rot_error(r_target: FloatArray, r: FloatArray) -> FloatArray:
    """Axis-angle vector (3,) rotating ``r`` onto ``r_target`` (world frame)."""
    e = matmul(r_target, r.T)
    angle = math.acos(max(-1.0, min(1.0, (float(np.trace(e)) - 1.0) / 2.0)))
    if angle < 1e-9:
        return np.zeros(3)
    axis = np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])
    n = norm(axis)
    if n < 1e-9:  # 180°: any perpendicular axis
        w, v = np.linalg.eigh(e + e.T)
        axis = v[:, int(np.argmax(w))]
        return axis * angle
    return axis / n * angle


def ik(
    position_m: FloatArray, rotation: FloatArray, q0: FloatArray, base: FloatArray,
    iterations: int = 8, damping: float = 0.02, max_step_rad: float = 0.3, tol_m: float = 2e-5,
    rest: FloatArray | None = None, rest_gain: float = 0.05,
) -> tuple[FloatArray, float]:  # fmt: skip
    """Damped-least-squares IK from ``q0``: joint angles (6,) rad within ±2π putting the TCP at
    ``position_m`` with ``rotation`` (3×3), and the remaining position error (m). With ``rest``
    the redundancy left by the damping is used to stay near that posture (elbow up)."""
    q = np.asarray(q0, dtype=np.float64).copy()
    target = np.asarray(position_m, dtype=np.float64)
    err_pos = math.inf
    for it in range(iterations):
        fr = frames(q, base)  # the TCP pose and the Jacobian from one pass down the chain
        t = fr[-1]
        e = np.concatenate([target - t[:3, 3], 0.5 * _rot_error(rotation, t[:3, :3])])
        err_pos = norm(e[:3])
        if err_pos < tol_m and norm(e[3:]) < 10 * tol_m:
            return q, err_pos  # the TCP error of these very angles
        jac = _jacobian(fr)
        # dq = Jᵀ (J Jᵀ + λ²I)⁻¹ e, solved without BLAS (see sim.portable_linalg)
        gram = matmul(jac, jac.T) + damping**2 * np.eye(6)
        dq = matmul(jac.T, solve_spd(gram, e))
        if rest is not None and it == 0:  # pull towards the rest posture in the null space
            v = rest_gain * (np.asarray(rest) - q)
            dq += v - matmul(jac.T, solve_spd(gram, matmul(jac, v)))
        n = float(np.max(np.abs(dq)))
        if n > max_step_rad:
            dq *= max_step_rad / n
        q = np.clip(q + dq, -UR5_JOINT_LIMIT_RAD, UR5_JOINT_LIMIT_RAD)
    t = fk(q, base)
    return q, norm(target - t[:3, 3])
