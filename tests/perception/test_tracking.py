"""Mask tracker behaviour on segmentation maps of moving objects (no network).

The maps are what the segmenter hands the tracker (per-pixel container/jug
probabilities at 1/4 resolution); the objects are discs moving across them.
"""

from __future__ import annotations

import numpy as np

from perception.segmentation import Segmentation, candidates_from_probs
from perception.tracking import ContainerTracker, TrackerParams, iou, iou_with_candidate

H, W, SCALE = 90, 160, 4


def disc(cx: float, cy: float, r: float) -> np.ndarray:
    yy, xx = np.mgrid[0:H, 0:W]
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


def seg_of(
    container: np.ndarray | None, jug: np.ndarray | None, jug_as_container: float = 0.0
) -> Segmentation:
    """Probability maps: container pixels 0.9 container; jug pixels mostly jug."""
    probs = np.zeros((3, H, W), np.float32)
    probs[0] = 1.0
    if jug is not None:
        probs[:, jug] = np.array([0.05, jug_as_container, 0.95 - jug_as_container])[:, None]
    if container is not None:
        probs[:, container] = np.array([0.05, 0.9, 0.05])[:, None]
    return Segmentation(probs, SCALE, (H * SCALE, W * SCALE), candidates_from_probs(probs, SCALE))


def test_follows_a_moving_container_and_ignores_the_jug() -> None:
    tr = ContainerTracker()
    results = []
    for t in range(30):
        c = disc(40 + 2 * t, 60, 6)
        j = disc(130, 30, 9)
        results.append(tr.update(None, segmentation=seg_of(c, j)))
        assert not results[-1].lost
        assert iou(results[-1].mask, c) > 0.9
    assert results[0].reinitialised and not any(r.reinitialised for r in results[1:])
    box = results[-1].box_px
    assert abs((box[0] + box[2]) / 2 - (40 + 2 * 29) * SCALE) < 2 * SCALE


def test_initialisation_prefers_candidate_near_the_hand() -> None:
    a, b = disc(30, 60, 6), disc(120, 60, 6)
    seg = seg_of(a | b, None)
    hand_near_b = np.array([[120 * SCALE + 30, 60 * SCALE]], float)
    r = ContainerTracker().update(None, hands_px=hand_near_b, segmentation=seg)
    assert iou(r.mask, b) > 0.9
    hand_near_a = np.array([[30 * SCALE - 30, 60 * SCALE], [np.nan, np.nan]], float)
    r = ContainerTracker().update(None, hands_px=hand_near_a, segmentation=seg)
    assert iou(r.mask, a) > 0.9


def test_jug_crossing_can_steal_the_track_then_it_reinitialises() -> None:
    """The jug (bigger, half container-like) passes over the container: the merged blob
    is followed, then the jug that leaves with most of it; the low container score
    later makes the tracker re-initialise on the container."""
    params = TrackerParams(patience=6)
    tr = ContainerTracker(params=params)
    c = disc(80, 55, 6)
    frames = []
    # jug sweeps right to left over the container, then keeps going
    for t in range(40):
        jx = 140 - 3 * t
        j = disc(jx, 50, 10)
        frames.append((c, j, tr.update(None, segmentation=seg_of(c, j, jug_as_container=0.3))))
    on_jug = [iou(r.mask, j & ~c) > 0.5 and iou(r.mask, c) < 0.2 for c, j, r in frames]
    assert any(on_jug), "the track never moved onto the jug"
    first = on_jug.index(True)
    reinit = [i for i, (_, _, r) in enumerate(frames) if r.reinitialised and i > first]
    assert reinit, "the tracker never re-initialised after locking onto the jug"
    assert frames[reinit[0]][2].reason == "score"
    assert iou(frames[-1][2].mask, c) > 0.9


def test_jump_and_disappearance() -> None:
    tr = ContainerTracker()
    tr.update(None, segmentation=seg_of(disc(30, 30, 6), None))
    r = tr.update(None, segmentation=seg_of(disc(140, 80, 6), None))  # teleport
    assert r.reinitialised and r.reason == "overlap" and not r.lost
    r = tr.update(None, segmentation=seg_of(None, None))
    assert r.lost and np.isnan(r.box_px).all() and r.mask.sum() == 0
    r = tr.update(None, segmentation=seg_of(disc(50, 50, 6), None))
    assert r.reinitialised and not r.lost


def test_area_change_reinitialises() -> None:
    tr = ContainerTracker()
    tr.update(None, segmentation=seg_of(disc(60, 45, 5), None))
    r = tr.update(None, segmentation=seg_of(disc(60, 45, 14), None))
    assert r.reinitialised and r.reason == "area"


def test_deterministic() -> None:
    def run() -> list[tuple[float, ...]]:
        tr = ContainerTracker()
        out = []
        for t in range(20):
            r = tr.update(
                None, segmentation=seg_of(disc(40 + 3 * t, 50, 6), disc(120 - 2 * t, 40, 9), 0.3)
            )
            out.append((*r.box_px.tolist(), r.score, r.reinitialised, r.lost))
        return out

    a, b = run(), run()
    assert np.array_equal(np.array(a, float), np.array(b, float), equal_nan=True)


def test_container_split_by_fingers_is_tracked_whole() -> None:
    """A hand across the middle splits the container's mask in two pieces; the track
    covers both. A jug beside it is not merged."""
    whole = np.zeros((H, W), bool)
    whole[30:60, 70:84] = True
    fingers = np.zeros((H, W), bool)
    fingers[42:47, 60:90] = True
    jug = disc(120, 45, 10)
    seg = seg_of(whole & ~fingers, jug)
    assert len(seg.candidates) == 3
    r = ContainerTracker().update(None, segmentation=seg)
    assert iou(r.mask, whole & ~fingers) == 1.0
    assert r.box_px.tolist() == [70 * SCALE, 30 * SCALE, 84 * SCALE, 60 * SCALE]
    r2 = ContainerTracker().update(None, segmentation=seg_of(whole & ~fingers, None))
    assert iou(r2.mask, whole & ~fingers) == 1.0


def test_a_track_on_the_foot_below_the_fingers_finds_the_bowl_above() -> None:
    """Started on the small piece under the fingers (the bowl was merged with the jug),
    the track takes the bowl back once it shows on its own: the parts are stacked within
    the gap allowed by the taller part, not the small one."""
    bowl = np.zeros((H, W), bool)
    bowl[20:50, 70:84] = True
    foot = np.zeros((H, W), bool)
    foot[56:59, 72:82] = True  # 3 px tall, 6 px below the bowl
    tr = ContainerTracker(params=TrackerParams(min_init_area=0.0))
    first = tr.update(None, segmentation=seg_of(foot, bowl, jug_as_container=0.0))
    assert iou(first.mask, foot) == 1.0
    later = tr.update(None, segmentation=seg_of(bowl | foot, None))
    assert iou(later.mask, bowl | foot) == 1.0


def test_specks_never_start_a_track() -> None:
    """A container-like speck (< min_init_area of the frame) does not start a track: the
    view stays lost until a real candidate shows, then the track starts there."""
    speck = np.zeros((H, W), bool)
    speck[80:83, 5:8] = True  # 9 px at 1/4: 0.06 % of the frame
    tr = ContainerTracker()
    assert tr.update(None, segmentation=seg_of(speck, None)).lost
    cup = disc(80, 40, 8)
    r = tr.update(None, segmentation=seg_of(speck | cup, None))
    assert not r.lost and r.reinitialised and iou(r.mask, cup) == 1.0


def test_iou_with_a_candidate_equals_the_full_frame_iou() -> None:
    rng = np.random.default_rng(5)
    overlapping = 0
    for _ in range(20):
        objs = disc(*rng.uniform(10, 80, 2), rng.uniform(2, 12)) | disc(
            *rng.uniform(60, 150, 1), rng.uniform(10, 80), rng.uniform(2, 12))
        seg = seg_of(objs, None)
        # the objects moved a little (overlapping) and a disc elsewhere
        prev = np.roll(objs, tuple(rng.integers(-4, 5, 2)), axis=(0, 1)) | disc(
            *rng.uniform(0, 160, 1), rng.uniform(0, 90), rng.uniform(0, 15))
        for c in seg.candidates:
            v = iou(prev, c.mask_lowres)
            overlapping += v > 0
            assert iou_with_candidate(prev, int(prev.sum()), c) == v
    assert overlapping >= 20
