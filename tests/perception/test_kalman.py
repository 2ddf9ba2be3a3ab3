"""Kalman filters: the vectorised bank equals filterpy filters; gating; smoothing."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import NDArray

from perception.kalman import FilterConfig, PointFilterBank, axis_model, filter_track
from replay.schema import FRAME_RATE_HZ

FloatArray = NDArray[np.float64]


class PointFilter:
    """The reference: one 3D point, constant acceleration, on filterpy's ``KalmanFilter``
    (9 states), with the bank's gating and re-initialisation."""

    def __init__(self, config: FilterConfig | None = None) -> None:
        self.config = config or FilterConfig()
        c = self.config
        kf = KalmanFilter(dim_x=9, dim_z=3)
        f = np.zeros((9, 9))
        h = np.zeros((3, 9))
        for axis in range(3):
            s = slice(3 * axis, 3 * axis + 3)
            f[s, s] = axis_model(c.dt_s)
            h[axis, 3 * axis] = 1.0
        kf.F, kf.H = f, h
        kf.Q = np.eye(9) * c.q_var
        kf.R = np.eye(3) * c.r_var
        self.kf = kf
        self.initialised = False
        self.rejected = 0
        self.coasting = 0

    def _init(self, z: FloatArray) -> None:
        self.kf.x = np.zeros((9, 1))
        self.kf.x[0::3, 0] = z
        self.kf.P = np.eye(9) * self.config.init_var
        self.initialised = True
        self.rejected = 0
        self.coasting = 0

    def update(self, z_m: FloatArray | None) -> tuple[FloatArray, bool]:
        """Advance one frame with measurement ``z_m`` (3,) m (None/NaN = missing).

        Returns (filtered position (3,) m or NaN, whether the measurement was accepted).
        """
        z = None if z_m is None else np.asarray(z_m, dtype=np.float64).reshape(3)
        valid = z is not None and bool(np.isfinite(z).all())
        if not self.initialised:
            if not valid:
                return np.full(3, np.nan), False
            assert z is not None
            self._init(z)
            return z.copy(), True
        self.kf.predict()
        accepted = False
        if valid:
            assert z is not None
            y = z - (self.kf.H @ self.kf.x)[:, 0]
            s = self.kf.H @ self.kf.P @ self.kf.H.T + self.kf.R
            d2 = float(y @ np.linalg.solve(s, y))
            if d2 <= self.config.gate_chi2 and np.linalg.norm(y) <= self.config.max_jump_m:
                self.kf.update(z)
                accepted = True
                self.rejected = 0
            else:
                self.rejected += 1
                if self.rejected >= self.config.reinit_after:
                    self._init(z)
                    return z.copy(), True
        self.coasting = 0 if accepted else self.coasting + 1
        if self.coasting > self.config.max_coast:
            return np.full(3, np.nan), accepted
        return self.kf.x[0::3, 0].copy(), accepted


def _track(rng: np.random.Generator, t: int = 90) -> np.ndarray:
    s = np.arange(t) / FRAME_RATE_HZ
    truth = np.stack([0.3 * np.sin(s), 0.1 * s, 0.7 + 0.05 * s**2], axis=1)
    return truth


def test_bank_matches_filterpy_filters_including_gaps_and_outliers() -> None:
    rng = np.random.default_rng(0)
    truth = _track(rng)
    n = 4
    z = truth[:, None, :] + rng.normal(0, 0.005, (len(truth), n, 3))
    z[10:14, 1] = np.nan  # drop-outs
    z[30, 2] += 2.0  # an outlier jump
    z[:5, 3] = np.nan  # late start
    bank = PointFilterBank(n)
    singles = [PointFilter() for _ in range(n)]
    for i in range(len(z)):
        out, acc = bank.update(z[i])
        for j, f in enumerate(singles):
            o, a = f.update(z[i, j])
            np.testing.assert_allclose(out[j], o, atol=1e-9, equal_nan=True)
            assert acc[j] == a, (i, j)


def test_gating_rejects_an_implausible_jump_and_reinitialises_when_it_persists() -> None:
    f = PointFilter(FilterConfig(reinit_after=3))
    for _ in range(10):
        out, ok = f.update(np.array([0.0, 0.0, 1.0]))
    out, ok = f.update(np.array([1.0, 0.0, 1.0]))
    assert not ok and abs(out[0]) < 0.05
    f.update(np.array([1.0, 0.0, 1.0]))
    out, ok = f.update(np.array([1.0, 0.0, 1.0]))
    assert ok and out[0] == 1.0


def test_filtering_reduces_noise_and_coasting_ends_in_nan() -> None:
    rng = np.random.default_rng(1)
    truth = _track(rng)
    z = truth + rng.normal(0, 0.01, truth.shape)
    out = filter_track(z[:, None, :])[:, 0]
    raw_err = np.linalg.norm(z - truth, axis=1)[15:].mean()
    filt_err = np.linalg.norm(out - truth, axis=1)[15:].mean()
    assert filt_err < raw_err
    gap = z.copy()
    gap[40:] = np.nan
    out = filter_track(gap[:, None, :], FilterConfig(max_coast=5))[:, 0]
    assert np.isfinite(out[44]).all() and np.isnan(out[45:]).all()
