"""Checks shared by the tests of the segmentation training's patch augmentations
(pipeline.training.segmentation_data: augment, studio_patch)."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

Patch = tuple[np.ndarray, np.ndarray]


def seeded_patches(make: Callable[[np.ndarray, np.ndarray, np.random.Generator], Patch],
                   img: np.ndarray, lab: np.ndarray, seed: int, seeds: Iterable[int]
                   ) -> list[Patch]:
    """Assert that ``make(img, lab, rng)`` gives the same patch twice from generators of
    ``seed``, and for each of ``seeds`` a uint8 image of ``img``'s shape with labels 0/1/2
    only (the person trains as background); return those patches for further checks."""
    a = [make(img, lab, np.random.default_rng(seed)) for _ in range(2)]
    assert np.array_equal(a[0][0], a[1][0]) and np.array_equal(a[0][1], a[1][1])
    out = []
    for s in seeds:
        x, y = make(img, lab, np.random.default_rng(s))
        assert x.shape == img.shape and x.dtype == np.uint8
        assert set(np.unique(y)) <= {0, 1, 2}
        out.append((x, y))
    return out
