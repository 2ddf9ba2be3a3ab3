"""Edge refinement of container masks (perception.refine, perception.mask_outline) on a
drawn scene."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.mask_outline import axis_parts, revolve_mask, snap_row_ends, trim_thin_ends
from perception.occlusion import hand_occlusion_mask
from perception.refine import (
    HAND_BONE_WIDTH,
    REFINEMENTS,
    fine_mask,
    grabcut_mask,
    guided_filter,
    refine,
    skin_pixels,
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


def _held_cup() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                         np.ndarray]:
    """The drawn cup held by a skin-coloured hand from the right: the back of the hand on
    the wall, three fingers across the cup's right half that the network (with the grip
    cue) calls container, and a thumb the detector draws across the cup's red (hidden
    behind it); returns image, probabilities, track, keypoints (1, 21, 2), finger pixels
    on the cup, true visible cup."""
    img, truth, probs, track = _scene()
    skin = (140, 170, 230)  # BGR
    fingers = np.zeros(truth.shape, np.uint8)
    for y in (60, 80, 100):
        cv2.line(fingers, (118, y), (165, y), 1, 12)
    img[fingers > 0] = skin
    cv2.rectangle(img, (165, 55), (205, 105), skin, -1)  # the back of the hand, off the cup
    small = cv2.resize(fingers.astype(np.float32), (60, 40), interpolation=cv2.INTER_AREA)
    probs = probs.copy()
    probs[1] = np.maximum(probs[1], np.minimum(1.0, 3 * small))
    probs[0] = 1 - probs[1]
    kp = np.full((1, 21, 2), np.nan)
    kp[0, 0] = (200, 80)  # wrist; middle knuckle (165, 80): palm 35 px
    for tip, y in zip((8, 12, 16), (60, 80, 100), strict=True):  # index, middle, ring
        for k, x in enumerate(np.linspace(165, 118, 4)):
            kp[0, tip - 3 + k] = (x, y)
    for k, (x, y) in enumerate(((190, 100), (150, 110), (125, 105), (108, 95))):
        kp[0, 1 + k] = (x, y)  # thumb: its last three joints on the cup's red
    visible = truth & (fingers == 0)
    return img, probs, track | (small > 0.05), kp, truth & (fingers > 0), visible


def test_skin_pixels_are_the_fingers_in_front_not_the_hidden_thumb() -> None:
    img, probs, track, kp, on_cup, visible = _held_cup()
    prob = cv2.resize(probs[1], (240, 160), interpolation=cv2.INTER_LINEAR)
    skin = skin_pixels(img, prob, kp)
    assert (skin & on_cup).sum() > 0.8 * on_cup.sum()
    assert not (skin & visible).any()  # the thumb's keypoints lie on red: colour decides
    assert np.array_equal(skin, skin_pixels(img, prob, kp))
    assert not skin_pixels(img, prob, None).any()
    # the hand off the container is its colour sample: without it nothing is decided
    no_back = img.copy()
    no_back[55:106, 166:206] = img[0, 0]
    assert not skin_pixels(no_back, np.where(prob < 0.3, 1.0, prob), kp).any()
    # grabcut (the opaque path of ``auto``) seeds them sure background
    bones = hand_occlusion_mask(kp, img.shape[:2], width_of_palm=HAND_BONE_WIDTH, hull=False)
    hinted = grabcut_mask(img, probs, track, 4, background_hint=bones)  # the bones alone
    a = refine("grabcut", img, probs, track, 4, hands_px=kp)
    assert _iou(a, visible) > _iou(hinted, visible) + 0.2  # measured 0.91 against 0.51
    assert not (a & skin).any()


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


def _band(noise: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """A dark upright band (columns 30–129, rows 20–99) on a light noisy wall (120x160) and
    its true mask."""
    rng = np.random.default_rng(5)
    img = np.clip(rng.normal(200, noise, (120, 160, 3)), 0, 255).astype(np.uint8)
    img[20:100, 30:130] = 60
    truth = np.zeros((120, 160), bool)
    truth[20:100, 30:130] = True
    return img, truth


def _ends(rows: np.ndarray) -> np.ndarray:
    """Each row's leftmost and rightmost set column, (n, 2)."""
    return np.array([(np.flatnonzero(r)[0], np.flatnonzero(r)[-1]) for r in rows])


def test_snap_row_ends_moves_each_side_to_the_outline() -> None:
    img, truth = _band()
    off = np.zeros_like(truth)
    off[20:100, 27:127] = True  # 3 px too far left (the reach is ±4 px): both ends move
    snapped = snap_row_ends(img, off)
    ends = _ends(snapped[20:100])
    # a step between two pixels peaks on both: the noise picks one, so within 1 px
    assert np.abs(ends - (30, 129)).max() <= 1, ends
    assert _iou(snapped, truth) > 0.98 > 0.95 > _iou(off, truth)  # measured 0.986, 0.942
    rows = np.flatnonzero(snapped.any(axis=1))
    assert rows[0] == 20 and rows[-1] == 99  # rows are not added or dropped
    assert np.array_equal(snapped, snap_row_ends(img, off))  # deterministic
    assert off[20:100, 27:127].all() and not off[:, 127:].any()  # the input is untouched


def test_snap_row_ends_keeps_gaps_flat_walls_and_small_masks() -> None:
    img, truth = _band()
    holed = truth.copy()
    holed[50:60, 55:65] = False  # a hole inside stays a hole: only the outer ends move
    assert not snap_row_ends(img, holed)[50:60, 55:65].any()
    flat = np.full((120, 160, 3), 128, np.uint8)  # no edge anywhere: nothing moves
    assert np.array_equal(snap_row_ends(flat, truth), truth)
    tiny = np.zeros_like(truth)
    tiny[30:32, 40:80] = True
    assert np.array_equal(snap_row_ends(img, tiny), tiny)
    noise = np.random.default_rng(1).integers(0, 256, (50, 60, 3), dtype=np.uint8)
    whole = np.ones((50, 60), bool)  # its ends are the image's edges, not its own: they stay
    assert np.array_equal(snap_row_ends(noise, whole), whole)
    inner = np.zeros_like(truth)
    inner[20:100, 50:110] = True  # 20 px inside the band's edges: out of reach, the flat
    moved = _ends(snap_row_ends(img, inner)[20:100]) - (50, 109)  # inside and its noise
    assert np.abs(moved).max() <= 1 and np.count_nonzero(moved) <= 0.1 * moved.size
