"""Small array helpers shared by the core, the log sinks and the simulator."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def finite_rows(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rows of ``a`` (N, D) without a NaN or inf (``a`` itself when all are finite: the
    per-frame case, where a whole-array test is ~10x cheaper than a per-row one)."""
    finite = np.isfinite(a)
    return a if finite.all() else a[finite.all(axis=1)]
