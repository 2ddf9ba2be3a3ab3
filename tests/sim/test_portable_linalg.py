"""The simulator's numbers do not depend on the CPU's BLAS kernels (sim.portable_linalg)."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim.portable_linalg import dot, matmul, norm, solve_spd


def test_small_products_and_solves_agree_with_numpy() -> None:
    rng = np.random.default_rng(7)
    a, b, v = rng.normal(size=(6, 4)), rng.normal(size=(4, 5)), rng.normal(size=4)
    np.testing.assert_allclose(matmul(a, b), a @ b, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(matmul(a, v), a @ v, rtol=1e-14, atol=1e-14)
    assert dot(v, v) == pytest.approx(float(v @ v), rel=1e-15)
    assert norm(np.array([3.0, 4.0])) == 5.0
    j = rng.normal(size=(6, 6))
    gram = j @ j.T + 0.02**2 * np.eye(6)
    rhs = rng.normal(size=6)
    np.testing.assert_allclose(gram @ solve_spd(gram, rhs), rhs, atol=1e-10)
    rhs2 = rng.normal(size=(6, 3))
    np.testing.assert_allclose(gram @ solve_spd(gram, rhs2), rhs2, atol=1e-10)
    with pytest.raises(np.linalg.LinAlgError, match="positive definite"):
        solve_spd(-np.eye(3), np.ones(3))


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="x86-64 kernels")
def test_a_run_is_bit_identical_under_other_openblas_kernels(tmp_path: Path) -> None:
    """OPENBLAS_CORETYPE picks the kernels another CPU would get (SSE3-only Prescott,
    AVX2+FMA Haswell): the arm, the contacts and every score come out byte-identical, so
    a golden log written on one machine matches on another."""
    exe = Path(sys.executable).with_name("handover")
    outs = []
    for core in ("Prescott", "Haswell"):
        out = tmp_path / core
        env = {**os.environ, "OPENBLAS_CORETYPE": core}
        done = subprocess.run(
            [str(exe), "simulate", "scripted:low", "--estimates", "scripted",
             "--cache-dir", str(tmp_path / "cache"), "--out", str(out)],
            capture_output=True, text=True, env=env, timeout=600, check=False)
        assert done.returncode == 0, done.stderr[-2000:]
        outs.append((out / "run.mcap").read_bytes())
    assert outs[0] == outs[1]
