"""The IK in Python floats is the array form's, bit for bit (sim.kinematics)."""

from __future__ import annotations

import math

import numpy as np

from sim import kinematics as kin
from sim.portable_linalg import matmul, norm, solve_spd
from sim.robot_model import UR5_JOINT_LIMIT_RAD
from sim.scene import HOME_JOINTS_RAD, TOOL_ROTATION


def _frames_arrays(q: np.ndarray, base: np.ndarray) -> list[np.ndarray]:
    """The DH chain with portable_linalg's array products (the form the golden logs were
    written with)."""
    out, t = [base], base
    for qi, const in zip(q, kin._CONST, strict=True):
        c, s = math.cos(float(qi)), math.sin(float(qi))
        rz = matmul(t[:, :2], np.array([[c, -s], [s, c]]))
        t = matmul(np.concatenate([rz, t[:, 2:]], axis=1), const)
        out.append(t)
    out.append(matmul(t, kin._TCP))
    return out


def _ik_arrays(pos: np.ndarray, rot: np.ndarray, q0: np.ndarray, base: np.ndarray,
               rest: np.ndarray | None) -> tuple[np.ndarray, float]:  # fmt: skip
    q = q0.copy()
    for it in range(8):
        fr = _frames_arrays(q, base)
        t = fr[-1]
        err = matmul(rot, t[:3, :3].T)
        angle = math.acos(max(-1.0, min(1.0, (float(np.trace(err)) - 1.0) / 2.0)))
        axis = np.array([err[2, 1] - err[1, 2], err[0, 2] - err[2, 0], err[1, 0] - err[0, 1]])
        rot_err = np.zeros(3) if angle < 1e-9 else axis / norm(axis) * angle
        e = np.concatenate([pos - t[:3, 3], 0.5 * rot_err])
        if norm(e[:3]) < 2e-5 and norm(e[3:]) < 2e-4:
            return q, norm(e[:3])
        z = np.stack([f[:3, 2] for f in fr[:6]])
        r = t[:3, 3] - np.stack([f[:3, 3] for f in fr[:6]])
        jac = np.concatenate([np.cross(z, r).T, z.T])
        gram = matmul(jac, jac.T) + 0.02**2 * np.eye(6)
        dq = matmul(jac.T, solve_spd(gram, e))
        if rest is not None and it == 0:
            v = 0.05 * (rest - q)
            dq += v - matmul(jac.T, solve_spd(gram, matmul(jac, v)))
        n = float(np.max(np.abs(dq)))
        if n > 0.3:
            dq *= 0.3 / n
        q = np.clip(q + dq, -UR5_JOINT_LIMIT_RAD, UR5_JOINT_LIMIT_RAD)
    return q, norm(pos - _frames_arrays(q, base)[-1][:3, 3])


def test_float_ik_matches_the_array_form_to_the_last_bit() -> None:
    rng = np.random.default_rng(3)
    base = kin.base_transform((0.0, 0.75, 0.74))
    home = np.asarray(HOME_JOINTS_RAD)
    for i in range(300):
        q0 = home + rng.normal(scale=0.5, size=6)
        if i % 5 == 0:
            q0[rng.integers(6)] = 0.0  # exact zeros: signed zeros must come out the same
        goal = _frames_arrays(q0 + rng.normal(scale=0.1 if i % 2 else 0.6, size=6), base)[-1]
        pos = goal[:3, 3] + rng.normal(scale=0.01, size=3)
        rot = TOOL_ROTATION if i % 3 else goal[:3, :3]
        rest = home if i % 2 else None
        want_q, want_err = _ik_arrays(pos, rot, q0, base, rest)
        got_q, got_err = kin.ik(pos, rot, q0, base, rest=rest)
        assert got_q.tobytes() == want_q.tobytes() and got_err == want_err
        for got, want in zip(kin.frames(q0, base), _frames_arrays(q0, base), strict=True):
            assert got.tobytes() == want.tobytes()
