"""The segmentation network and its candidates on real renders of the generator."""

from __future__ import annotations

import numpy as np
import pytest

from perception.segmentation import (
    DEFAULT_WEIGHTS,
    Candidate,
    ContainerSegmenter,
    candidates_from_probs,
    upsample_mask,
)


@pytest.fixture(scope="module")
def frames():  # type: ignore[no-untyped-def]
    """Whole views at 1/4 resolution rendered with a seed never used in training,
    upsampled to 1280x720 like the decoded frames the pipeline feeds in."""
    import cv2

    from pipeline.training.synth_source import synth_frames

    x, y = synth_frames(3, seed=515151, frames_per_scene=2, progress=False)
    big = [cv2.resize(f, (1280, 720), interpolation=cv2.INTER_LINEAR) for f in x]
    return big, y


def test_committed_weights_are_small() -> None:
    assert DEFAULT_WEIGHTS.stat().st_size < 500_000


def test_segments_the_container_on_real_renders(frames) -> None:  # type: ignore[no-untyped-def]
    big, labels = frames
    seg = ContainerSegmenter.load_default()
    results = seg.segment_batch(big)
    ious, found = [], 0
    for res, lab in zip(results, labels, strict=True):
        assert res.probs.shape == (3, 180, 320)
        np.testing.assert_allclose(res.probs.sum(axis=0), 1.0, atol=1e-4)
        truth = lab == 1
        if truth.sum() < 10:
            continue
        pred = res.probs.argmax(axis=0) == 1
        ious.append((pred & truth).sum() / (pred | truth).sum())
        best = max(res.candidates, key=lambda c: c.score, default=None)
        if best is not None and (best.mask_lowres & truth).sum() > 0.3 * truth.sum():
            found += 1
    assert len(ious) >= 6
    assert float(np.median(ious)) > 0.4, ious
    assert found >= 0.6 * len(ious)


def test_deterministic(frames) -> None:  # type: ignore[no-untyped-def]
    big, _ = frames
    seg = ContainerSegmenter.load_default()
    a = seg.probabilities(big[:2])
    b = seg.probabilities(big[:2])
    assert np.array_equal(a, b)


def test_candidates_from_probability_maps() -> None:
    probs = np.zeros((3, 20, 30), np.float32)
    probs[0] = 1
    probs[:, 2:8, 3:6] = np.array([0.1, 0.8, 0.1])[:, None, None]  # container 6x3
    probs[:, 10:18, 20:28] = np.array([0.1, 0.2, 0.7])[:, None, None]  # jug 8x8
    probs[:, 0, 29] = np.array([0, 1, 0])  # 1-px speck: noise
    cands = candidates_from_probs(probs, 4)
    assert len(cands) == 2 and all(isinstance(c, Candidate) for c in cands)
    c, j = cands
    assert c.score == pytest.approx(0.8) and j.jug_score == pytest.approx(0.7)
    assert c.box_px.tolist() == [12, 8, 24, 32] and c.area_px == 18 * 16
    assert c.mask((80, 120)).sum() == 18 * 16
    assert upsample_mask(c.mask_lowres, 4, (81, 119)).shape == (81, 119)
