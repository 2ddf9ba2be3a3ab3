"""Array helpers of the core (replay.arrays)."""

from __future__ import annotations

import numpy as np

from replay.arrays import finite_rows


def test_finite_rows_drops_rows_with_nan_or_inf_and_keeps_the_rest_in_order() -> None:
    a = np.array([[0.0, 1.0], [np.nan, 2.0], [3.0, np.inf], [4.0, 5.0]])
    assert np.array_equal(finite_rows(a), [[0.0, 1.0], [4.0, 5.0]])
    assert finite_rows(np.full((2, 3), np.nan)).shape == (0, 3)


def test_an_all_finite_array_is_returned_as_it_is() -> None:
    a = np.arange(6.0).reshape(3, 2)
    assert finite_rows(a) is a
