"""Edge refinement of container masks (perception.refine) on a drawn scene."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.refine import REFINEMENTS, fine_mask, guided_filter, refine


def _scene() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A red cup-like trapezoid on a textured grey wall (160x240), its true mask, and
    blocky 1/4-resolution probabilities that spill one block past its edges."""
    rng = np.random.default_rng(3)
    img = np.clip(rng.normal(150, 6, (160, 240, 3)), 0, 255).astype(np.uint8)
    truth = np.zeros((160, 240), np.uint8)
    cv2.fillPoly(truth, [np.array([[98, 42], [142, 42], [136, 122], [104, 122]], np.int32)], 1)
    img[truth > 0] = (30, 30, 200)
    small = cv2.resize(truth.astype(np.float32), (60, 40), interpolation=cv2.INTER_AREA)
    grown = cv2.dilate((small > 0.05).astype(np.uint8), np.ones((3, 3), np.uint8))
    probs = np.zeros((3, 40, 60), np.float32)
    probs[1] = np.where(grown > 0, 0.55, 0.02) + 0.4 * small
    probs[0] = 1 - probs[1]
    return img, truth > 0, probs, grown > 0


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_refinements_snap_to_the_edges() -> None:
    img, truth, probs, track = _scene()
    base = _iou(fine_mask(probs, track, 4, truth.shape), truth)
    guided = _iou(refine("guided", img, probs, track, 4), truth)
    grab = _iou(refine("grabcut", img, probs, track, 4), truth)
    assert base < 0.85  # the blocky mask spills past the cup
    assert guided > base + 0.03
    assert grab > 0.95


def test_refinements_are_deterministic_and_named() -> None:
    img, _, probs, track = _scene()
    for m in REFINEMENTS:
        a, b = refine(m, img, probs, track, 4), refine(m, img, probs, track, 4)
        assert a.shape == img.shape[:2] and np.array_equal(a, b)
    with pytest.raises(ValueError, match="unknown refinement"):
        refine("magic", img, probs, track, 4)


def test_guided_filter_keeps_a_constant() -> None:
    g = np.random.default_rng(0).random((20, 30)).astype(np.float32)
    out = guided_filter(g, np.full((20, 30), 0.7, np.float32), 3, 1e-3)
    assert np.allclose(out, 0.7, atol=1e-4)
