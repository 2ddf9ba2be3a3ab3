"""Constant-acceleration Kalman filters for 3D points (DESIGN §5).

State per axis: position (m), velocity (m/s), acceleration (m/s²); time step
``dt = 1/30`` s, process noise ``Q = 0.007·I``, measurement noise
``R = 0.05·I``. Measurements whose innovation is implausible (Mahalanobis
distance above a χ² gate, or a jump larger than ``max_jump_m`` from the
prediction) are skipped; after ``reinit_after`` consecutive rejections the
filter restarts on the new measurement (the target really moved). A filter
that has had no accepted measurement for ``max_coast`` frames reports NaN.

:class:`PointFilterBank` runs N independent filters at once in numpy,
exploiting that x, y and z share F, Q, R and hence the covariance (the container
centroid, the 2 × 21 hand keypoints). The tests check it against filterpy's
``KalmanFilter`` with the full 9-state equations (filterpy is only that reference,
in the ``[dev]`` extra).

>>> import numpy as np
>>> bank = PointFilterBank(1)
>>> [float(bank.update(np.array([[0.01 * i, 0, 0]]))[0][0, 0].round(3)) for i in range(3)]
[0.0, 0.005, 0.011]
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from replay.schema import FRAME_RATE_HZ

FloatArray = NDArray[np.float64]

DT_S = 1.0 / FRAME_RATE_HZ
Q_VAR = 0.007
R_VAR = 0.05
CHI2_GATE_3DOF = 16.27  # p = 0.001


@dataclasses.dataclass(frozen=True)
class FilterConfig:
    """Filter parameters (DESIGN §5 defaults). Lengths in m, time in s."""

    dt_s: float = DT_S
    q_var: float = Q_VAR
    r_var: float = R_VAR
    init_var: float = R_VAR
    gate_chi2: float = CHI2_GATE_3DOF
    max_jump_m: float = 0.25
    reinit_after: int = 5
    max_coast: int = 15


def axis_model(dt: float) -> FloatArray:
    """Constant-acceleration transition of one axis over ``dt`` s: (p, v, a) → (p, v, a)."""
    return np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])


class PointFilterBank:
    """N independent constant-acceleration 3D point filters, vectorised.

    The equations of a 9-state filter per point: each filter's state is (3 axes, 3)
    and its 3×3 per-axis covariance is shared by the axes.
    """

    def __init__(self, n: int, config: FilterConfig | None = None) -> None:
        self.config = config or FilterConfig()
        self.n = n
        self.f = axis_model(self.config.dt_s)
        self.x = np.zeros((n, 3, 3))  # (filter, axis, [p, v, a])
        self.p = np.zeros((n, 3, 3))
        self.initialised = np.zeros(n, bool)
        self.rejected = np.zeros(n, int)
        self.coasting = np.zeros(n, int)

    def update(self, z_m: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Advance all filters one frame with measurements (N, 3) m (NaN rows = missing).

        Returns (filtered positions (N, 3) m, NaN where uninitialised or coasting
        too long; accepted mask (N,)).
        """
        c = self.config
        z = np.asarray(z_m, dtype=np.float64).reshape(self.n, 3)
        valid = np.isfinite(z).all(1)
        accepted = np.zeros(self.n, bool)
        fresh = valid & ~self.initialised
        # predict the initialised ones
        run = self.initialised.copy()
        f = self.f
        self.x[run] = np.einsum("ij,naj->nai", f, self.x[run])
        self.p[run] = f @ self.p[run] @ f.T + np.eye(3) * c.q_var
        # innovation on position: H picks state 0 of each axis
        y = z - self.x[:, :, 0]
        s = self.p[:, 0, 0] + c.r_var  # (N,) scalar per axis, shared
        with np.errstate(invalid="ignore"):
            d2 = np.sum(y * y, axis=1) / s
            jump = np.linalg.norm(y, axis=1)
            ok = run & valid & (d2 <= c.gate_chi2) & (jump <= c.max_jump_m)
        if ok.any():
            gain = self.p[ok, :, 0] / s[ok, None]  # (m, 3)
            self.x[ok] += gain[:, None, :] * y[ok][:, :, None]
            self.p[ok] = self.p[ok] - gain[:, :, None] * self.p[ok, 0, :][:, None, :]
            self.rejected[ok] = 0
            accepted |= ok
        bad = run & valid & ~ok
        self.rejected[bad] += 1
        restart = fresh | (bad & (self.rejected >= c.reinit_after))
        if restart.any():
            self.x[restart] = 0.0
            self.x[restart, :, 0] = z[restart]
            self.p[restart] = np.eye(3) * c.init_var
            self.initialised[restart] = True
            self.rejected[restart] = 0
            accepted |= restart
        self.coasting = np.where(accepted, 0, self.coasting + 1)
        out = self.x[:, :, 0].copy()
        out[~self.initialised | (self.coasting > c.max_coast)] = np.nan
        return out, accepted


def filter_track(points_m: FloatArray, config: FilterConfig | None = None) -> FloatArray:
    """Filter a whole track (T, N, 3) m frame by frame → (T, N, 3) m."""
    pts = np.asarray(points_m, dtype=np.float64)
    t, n = pts.shape[:2]
    bank = PointFilterBank(n, config)
    out = np.empty_like(pts)
    for i in range(t):
        out[i], _ = bank.update(pts[i])
    return out
