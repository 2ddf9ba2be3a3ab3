"""Edge refinement of container masks (perception.refine) on a drawn scene."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.refine import (
    REFINEMENTS,
    axis_parts,
    fine_mask,
    grabcut_mask,
    guided_filter,
    refine,
    revolve_mask,
    trim_thin_ends,
)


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


def _cup(h: int = 200, w: int = 200, tilt: float = 0.0) -> np.ndarray:
    """A cup's silhouette (top 60 px wide, bottom 40 px, rows 40-160) about the axis
    x = 100 + tilt * (y - 100)."""
    ys, xs = np.mgrid[0:h, 0:w]
    half = 30 - 10 * (ys - 40) / 120
    return (np.abs(xs - (100 + tilt * (ys - 100))) <= half) & (ys >= 40) & (ys <= 160)


def test_revolve_completes_a_clear_glass_and_a_hidden_side() -> None:
    truth = _cup()
    seen = truth.copy()
    seen[60:100, 112:] = False  # a faint right side the network misses (a third of rows)
    seen[70:90, 85:100] = False  # a hole where the glass shows only the background
    before = seen.copy()
    out = revolve_mask(seen)
    assert np.array_equal(seen, before)  # pure
    assert _iou(seen, truth) < 0.85 and _iou(out, truth) > 0.95
    # a hand over the right half: its end is not reliable there, the left side decides
    hand = np.zeros_like(truth)
    hand[60:140, 104:150] = True
    held = truth & ~hand
    assert _iou(revolve_mask(held, hand), truth) > 0.95
    assert _iou(revolve_mask(held), truth) < _iou(revolve_mask(held, hand), truth)
    # a tilted cup keeps its tilt; too few rows: returned unchanged
    tilted = _cup(tilt=0.15)
    assert _iou(revolve_mask(tilted & ~hand, hand), tilted) > 0.9
    tiny = np.zeros((20, 20), bool)
    tiny[5:7, 5:9] = True
    assert np.array_equal(revolve_mask(tiny), tiny)


def test_parts_along_the_axis_and_thin_ends() -> None:
    glass = _cup()
    glass[120:150] = False  # a missed stem: the foot (rows 150-160) is its own part
    blob = np.zeros_like(glass)
    blob[20:40, 170:190] = True  # something else beside it
    kept = axis_parts(glass | blob)
    assert kept[155, 100] and not kept[30, 180]
    spout = _cup()
    spout[10:40, 98:102] = True  # a 4 px stream on the cup (median width ~50 px)
    assert not trim_thin_ends(spout)[20, 100] and trim_thin_ends(spout)[100, 100]
    bottle = np.zeros((200, 200), bool)
    bottle[20:60, 90:110] = True  # a neck 1/3 of the body
    bottle[60:180, 70:130] = True
    assert np.array_equal(trim_thin_ends(bottle), bottle)


def test_hand_bones_are_probable_background_for_grabcut() -> None:
    """Skin-coloured fingers across a red cup that the network (with the grip cue) calls
    container: seeded as probable background, GrabCut's colour models take them out."""
    img, truth, probs, track = _scene()
    fingers = np.zeros(truth.shape, np.uint8)
    for y in (60, 80, 100):
        cv2.line(fingers, (118, y), (160, y), 1, 8)
    img[fingers > 0] = (140, 170, 230)  # skin (BGR)
    small = cv2.resize(fingers.astype(np.float32), (60, 40), interpolation=cv2.INTER_AREA)
    probs = probs.copy()
    probs[1] = np.maximum(probs[1], np.minimum(1.0, 3 * small))
    probs[0] = 1 - probs[1]
    track = track | (small > 0.05)
    visible = truth & (fingers == 0)
    plain = grabcut_mask(img, probs, track, 4)
    hinted = grabcut_mask(img, probs, track, 4, background_hint=fingers > 0)
    assert _iou(hinted, visible) > _iou(plain, visible) + 0.03
    # the same through refine(): keypoints along the fingers (21 per hand, as a detector)
    kp = np.full((1, 21, 2), np.nan)
    kp[0, 0] = (195, 80)  # wrist; middle knuckle (160, 80): palm 35 px -> bones 7 px wide
    for tip, y in zip((8, 12, 16), (60, 80, 100), strict=True):  # index, middle, ring
        for k, x in enumerate(np.linspace(160, 118, 4)):
            kp[0, tip - 3 + k] = (x, y)
    a = refine("grabcut", img, probs, track, 4, hands_px=kp)
    b = refine("revolve", img, probs, track, 4, hands_px=kp)
    assert _iou(a, visible) > _iou(plain, visible)
    assert np.array_equal(b, refine("revolve", img, probs, track, 4, hands_px=kp))


def test_auto_refinement_follows_the_opaque_probability() -> None:
    img, _, probs, track = _scene()
    grab, rev = (refine(m, img, probs, track, 4) for m in ("grabcut", "revolve"))
    assert np.array_equal(refine("auto", img, probs, track, 4, opaque_prob=0.9), grab)
    for p in (0.1, None, float("nan")):  # see-through, or not known: completed
        assert np.array_equal(refine("auto", img, probs, track, 4, opaque_prob=p), rev)


def test_revolve_fills_a_missed_side_but_never_the_jug() -> None:
    """A clear cup whose right side the network misses over half its height: ``revolve``
    completes it from the rows where both sides show, unless the network gives the
    missed pixels to the jug."""
    img, truth, probs, track = _scene()
    img[truth] = (150, 150, 150)  # clear: the cup shows the wall
    probs = probs.copy()
    rows, cols = slice(15, 26), slice(28, 60)  # full resolution: y 60-104, x >= 112
    probs[1][rows, cols] = 0.02
    probs[0] = 1 - probs[1]
    track = track.copy()
    track[rows, cols] = False
    grab = refine("grabcut", img, probs, track, 4)
    rev = refine("revolve", img, probs, track, 4)
    missed = truth.copy()
    missed[:60], missed[104:], missed[:, :120] = False, False, False
    assert (grab & missed).sum() < 0.5 * missed.sum()  # GrabCut follows the network
    assert (rev & missed).sum() > 0.9 * missed.sum()  # the completion restores it
    assert _iou(rev, truth) > _iou(grab, truth) + 0.05
    jug = probs.copy()
    jug[2][rows, cols], jug[0][rows, cols] = 0.9, 0.08
    added = refine("revolve", img, jug, track, 4) & ~refine("grabcut", img, jug, track, 4)
    assert not (added & missed).any()
