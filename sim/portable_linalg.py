"""Small-matrix linear algebra that rounds the same on every CPU (no BLAS, no LAPACK).

NumPy sends ``a @ b``, ``np.dot``, ``np.linalg.norm`` of a vector and
``np.linalg.inv`` to OpenBLAS, which picks its kernels by CPU at run time
(Haswell, Zen, SkylakeX, …): they sum in different orders and use FMA or not,
so the last bit of a 4×4 product differs between machines. The simulator's
contacts amplify a last-bit difference in the arm's joint angles into
percent-level differences of the grasp forces, and the golden logs would only
match on the CPU that wrote them. These functions use element-wise products
and sums over short axes, whose rounding NumPy fixes for every CPU, so a run
gives the same numbers on every x86-64 machine (tested with
``OPENBLAS_CORETYPE`` set to other kernels).

>>> import numpy as np
>>> a = np.arange(6.0).reshape(2, 3)
>>> bool(np.array_equal(matmul(a, a.T), np.array([[5.0, 14.0], [14.0, 50.0]])))
True
>>> norm(np.array([3.0, 4.0]))
5.0
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
_add_reduce = np.add.reduce  # np.sum without its Python wrapper (the same ufunc reduction)


def matmul(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a @ b`` for a matrix ``a`` (m, k) and a matrix (k, n) or vector (k,) ``b``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    product: FloatArray
    if b.ndim == 1:
        product = _add_reduce(a * b[None, :], axis=1)
    else:
        product = _add_reduce(a[:, :, None] * b[None, :, :], axis=1)
    return product


def rows_matmul(points: FloatArray, m: FloatArray) -> FloatArray:
    """``points @ m`` for row vectors ``points`` (n, k) and a matrix ``m`` (k, j)."""
    return matmul(np.asarray(points, dtype=np.float64), m)


def dot(u: FloatArray, v: FloatArray) -> float:
    """Inner product of two vectors of the same length."""
    return float(_add_reduce(np.asarray(u, dtype=np.float64) * np.asarray(v, dtype=np.float64)))


def norm(v: FloatArray) -> float:
    """Euclidean length of a vector (same units as ``v``)."""
    return math.sqrt(dot(v, v))


def solve_spd(a: FloatArray, b: FloatArray) -> FloatArray:
    """``x`` with ``a @ x = b`` for a symmetric positive-definite ``a`` (n, n), by Cholesky.

    ``b`` is a vector (n,) or a matrix (n, k). In Python floats: every sum runs from 0.0
    over its terms in index order, which is how NumPy sums the short (< 8) rows of the
    array form of this solver, so the result is the same to the last bit, and fast for the
    IK's 6×6 systems."""
    rhs = np.array(b, dtype=np.float64)
    n = rhs.shape[0] if rhs.ndim else 0
    lower = cholesky_rows(np.asarray(a, dtype=np.float64).tolist())
    y = rhs.reshape(n, -1).tolist()
    for c in range(len(y[0]) if n else 0):
        col = solve_cholesky_rows(lower, [row[c] for row in y])
        for row, v in zip(y, col, strict=True):
            row[c] = v
    return np.array(y, dtype=np.float64).reshape(rhs.shape)


def cholesky_rows(rows: list[list[float]]) -> list[list[float]]:
    """Lower Cholesky factor (rows of Python floats) of a symmetric positive-definite matrix
    given as rows; LinAlgError when it is not positive definite. Sums as :func:`solve_spd`."""
    n = len(rows)
    lower = [[0.0] * n for _ in range(n)]
    for j in range(n):
        lj = lower[j]
        acc = 0.0
        for k in range(j):
            acc += lj[k] * lj[k]
        d = rows[j][j] - acc
        if not d > 0.0:
            raise np.linalg.LinAlgError("matrix is not positive definite")
        ljj = math.sqrt(d)
        lj[j] = ljj
        for i in range(j + 1, n):
            li = lower[i]
            acc = 0.0
            for k in range(j):
                acc += li[k] * lj[k]
            li[j] = (rows[i][j] - acc) / ljj
    return lower


def solve_cholesky_rows(lower: list[list[float]], b: list[float]) -> list[float]:
    """``x`` with ``L Lᵀ x = b`` for the factor of :func:`cholesky_rows` and a vector ``b``
    (Python floats in and out; sums as :func:`solve_spd`)."""
    n = len(lower)
    y = list(b)
    for i in range(n):  # forward: L y = b
        li = lower[i]
        acc = 0.0
        for k in range(i):
            acc += li[k] * y[k]
        y[i] = (y[i] - acc) / li[i]
    for i in reversed(range(n)):  # backward: Lᵀ x = y
        acc = 0.0
        for k in range(i + 1, n):
            acc += lower[k][i] * y[k]
        y[i] = (y[i] - acc) / lower[i][i]
    return y
