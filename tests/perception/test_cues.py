"""The appearance-independent cues (perception.cues): the holding hand's grip, the table
plane and stereo consistency, on constructed inputs and on the ground truth of a
committed sample recording (its real calibration, its true masks and hands)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from perception.cues import (
    MISSING,
    OUTSIDE,
    CueParams,
    StereoCue,
    Workspace,
    container_grip,
    epipolar_lookup,
    epipolar_segments,
    fuse_cues,
    grip_centre_px,
    grip_prior,
    grip_priors,
    hand_pixels,
    holding_weights,
    palm_length_px,
    ray_segments,
    segment_samples,
    stereo_support,
    workspace_support,
)
from perception.lode import look_at
from perception.pixels import CueCombiner, parse_cues
from perception.segmentation import Segmentation
from replay.calibration import from_extrinsics

SAMPLES = Path(__file__).resolve().parents[2] / "recordings"
K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])


def two_cameras() -> tuple[np.ndarray, np.ndarray]:
    """Projections of two cameras 1.4 m from the board, 0.6 m above the table (CCM-like)."""
    out = []
    for az in (-0.6, 0.6):
        eye = np.array([1.4 * np.sin(az), -1.4 * np.cos(az), 0.6])
        r, t = look_at(eye, np.array([0.0, 0.0, 0.06]))
        out.append(from_extrinsics(K, r, t).projection)
    return out[0], out[1]


def project(p: np.ndarray, x: np.ndarray) -> np.ndarray:
    h = x @ p[:, :3].T + p[:, 3]
    return h[..., :2] / h[..., 2:3]


def gripping_hand(centre: tuple[float, float], palm: float) -> np.ndarray:
    """21 keypoints of a hand whose fingers close at ``centre`` (px), palm length ``palm``."""
    kp = np.full((21, 2), np.nan)
    cx, cy = centre
    kp[0] = (cx + palm * 1.2, cy + palm * 0.4)  # wrist
    kp[9] = (cx + palm * 0.4, cy)  # middle knuckle
    rng = np.random.default_rng(0)
    for j in (3, 4, 6, 7, 8, 10, 11, 12, 14, 15, 16, 18, 19, 20):
        kp[j] = (cx + rng.normal(0, 2), cy + rng.normal(0, 2))
    return kp


def test_grip_prior_peaks_where_the_fingers_close_and_scales_with_the_hand() -> None:
    kp = gripping_hand((100.0, 60.0), 40.0)
    assert palm_length_px(kp) == pytest.approx(np.hypot(0.8 * 40, 0.4 * 40))
    assert np.allclose(grip_centre_px(kp), (100, 60), atol=2)
    prior = grip_prior(kp[None], (30, 50), scale=4)
    r, c = np.unravel_index(np.argmax(prior), prior.shape)
    assert abs(c * 4 + 1.5 - 100) <= 4 and abs(r * 4 + 1.5 - 60) <= 4
    assert prior.max() > 0.95 and prior[0, 0] < 0.05
    # taller than wide: one palm length away vertically keeps more than horizontally
    palm = palm_length_px(kp)
    sy, sx = int(round((60 + palm) / 4)), int(round((100 + palm) / 4))
    assert prior[min(sy, 29), 25] > prior[15, min(sx, 49)]
    # a hand twice as big spreads twice as far (4× the area)
    small = grip_prior(gripping_hand((240.0, 160.0), 20.0)[None], (80, 120), scale=4)
    big = grip_prior(gripping_hand((240.0, 160.0), 40.0)[None], (80, 120), scale=4)
    assert 3.0 < (big > 0.5).sum() / (small > 0.5).sum() < 5.0


def test_grip_prior_without_a_usable_hand_is_zero() -> None:
    assert not grip_prior(np.full((2, 21, 2), np.nan), (10, 10), 4).any()
    few = np.full((21, 2), np.nan)
    few[[0, 9, 8]] = [(10, 10), (12, 12), (14, 14)]  # 1 grip joint: not a grip
    assert not grip_prior(few[None], (10, 10), 4).any()
    assert not grip_prior(np.zeros((0, 21, 2)), (10, 10), 4).any()


def test_rays_cross_the_working_volume_above_the_table_only() -> None:
    p1, _ = two_cameras()
    a, b, hit = ray_segments(p1, (60, 80), 4, Workspace())
    ends = np.concatenate([a[hit], b[hit]])
    ws = Workspace()
    assert (ends >= np.array(ws.lo_m) - 1e-9).all() and (ends <= np.array(ws.hi_m) + 1e-9).all()
    assert 0.3 < hit.mean() < 1.0
    # the image of a point on the table is crossed; a point below the table is not
    # distinguishable by its pixel, but a ray that only meets the floor beyond the box is
    tiny = Workspace((-0.1, -0.1, -0.01), (0.1, 0.1, 0.2))
    sup = workspace_support(p1, (60, 80), 4, tiny)
    uv = project(p1, np.array([[0.0, 0.0, 0.05], [0.0, 0.0, -0.5]]))
    on = sup[int(uv[0, 1] // 4), int(uv[0, 0] // 4)]
    below = sup[min(59, int(uv[1, 1] // 4)), int(uv[1, 0] // 4)]
    assert on == 1.0 and below == 0.0
    assert 0.01 < sup.mean() < 0.5


def test_epipolar_lookup_finds_the_other_view_of_a_point() -> None:
    p1, p2 = two_cameras()
    shape, scale = (60, 80), 4
    lk = epipolar_lookup(p1, p2, shape, scale, shape, scale, Workspace())
    x = np.array([0.02, -0.03, 0.08])
    u1, u2 = project(p1, x[None])[0], project(p2, x[None])[0]
    row = int(u1[1] // scale) * shape[1] + int(u1[0] // scale)
    target = int(u2[1] // scale) * shape[1] + int(u2[0] // scale)
    cols, rows = lk[row] % shape[1], lk[row] // shape[1]
    ok = lk[row] >= 0
    d = np.hypot(cols[ok] - target % shape[1], rows[ok] - target // shape[1])
    assert d.min() <= 1.0  # the segment passes through the point's image
    # consecutive samples at most ~1 low-res px apart: no object is stepped over
    steps = np.hypot(np.diff(cols[ok]), np.diff(rows[ok]))
    assert steps.max() <= 1.5
    assert lk.min() >= MISSING and lk.max() < shape[0] * shape[1]


def test_stereo_support_keeps_a_consistent_object_and_drops_a_phantom() -> None:
    p1, p2 = two_cameras()
    shape, scale = (60, 80), 4
    cue = StereoCue.build((p1, p2), shape, scale)
    # a small vertical object at the board centre seen by both views, plus a phantom
    # blob in view 1 whose rays cannot meet anything in view 2
    pts = np.array([[dx, dy, z] for dx in (-0.02, 0, 0.02) for dy in (-0.02, 0, 0.02)
                    for z in np.linspace(0.0, 0.12, 13)])
    probs = []
    for p in (p1, p2):
        m = np.zeros(shape, np.float32)
        uv = project(p, pts) / scale
        m[uv[:, 1].astype(int), uv[:, 0].astype(int)] = 0.95
        probs.append(m)
    real1 = probs[0] > 0.5
    # a phantom in view 1: the image of a point away from the object's epipolar planes
    u, v = (project(p1, np.array([[0.4, 0.4, 0.5]]))[0] / scale).astype(int)
    phantom = np.zeros(shape, bool)
    phantom[v - 1:v + 2, u - 1:u + 2] = True
    assert not (phantom & real1).any()
    probs[0][phantom] = 0.95
    s1, s2 = cue.supports((probs[0], probs[1]))
    assert s1[real1].min() > 0.9 and s2[probs[1] > 0.5].min() > 0.9
    assert s1[phantom].max() < 0.5
    # a hand in front of the object in view 2 cannot refute view 1
    unknown = np.zeros(shape, bool)
    hidden = probs[1] > 0.5
    unknown[hidden] = True
    p2_hidden = np.where(hidden, 0.0, probs[1]).astype(np.float32)
    s1h = stereo_support(cue.lookups[0], p2_hidden, shape, unknown)
    assert s1h[real1].min() > 0.9
    s1n = stereo_support(cue.lookups[0], p2_hidden, shape, None)
    assert s1n[real1].max() < 0.5


def test_lookup_rows_on_demand_equal_the_full_lookup() -> None:
    """StereoCue fills a pixel's lookup row when the pixel is first active: the rows, and
    the supports of any sequence of frames, equal those of the whole lookup built at
    once; a sample the other camera does not see counts as ``outside_support``."""
    p1, p2 = two_cameras()
    shape, scale = (60, 80), 4
    full = epipolar_lookup(p1, p2, shape, scale, shape, scale, Workspace())
    seg = epipolar_segments(p1, p2, shape, scale, shape, scale, Workspace())
    rng = np.random.default_rng(3)
    rows = np.sort(rng.choice(full.shape[0], 500, replace=False))
    assert np.array_equal(segment_samples(seg, rows), full[rows])
    cue = StereoCue.build((p1, p2), shape, scale)
    for _ in range(4):  # moving blobs: rows filled frame by frame
        probs = []
        for _v in range(2):
            m = np.zeros(shape, np.float32)
            y, x = rng.integers(5, 55), rng.integers(5, 75)
            m[y - 5:y + 5, x - 4:x + 4] = rng.uniform(0.3, 1.0)
            m[rng.random(shape) < 0.02] = 0.05
            probs.append(m)
        unknown = rng.random(shape) < 0.05
        s1, s2 = cue.supports((probs[0], probs[1]), (None, unknown))
        a1, a2 = probs[0] >= 0.02, probs[1] >= 0.02
        e1 = stereo_support(full, probs[1], shape, unknown, active=a1)
        assert np.array_equal(s1, e1) and (s1[~a1] == 1).all()
        assert np.array_equal(s2, stereo_support(cue.lookups[1], probs[0], shape, active=a2))
    assert np.array_equal(cue.lookups[0], full)
    # OUTSIDE samples read outside_support, MISSING ones 0 (a row of each kind)
    out_row = np.flatnonzero((full == OUTSIDE).any(axis=1) & (full < 0).all(axis=1))
    assert out_row.size
    s = stereo_support(full, np.zeros(shape, np.float32), shape, outside=0.5)
    assert (s.ravel()[out_row] == 0.5).all()
    miss_row = np.flatnonzero((full == MISSING).all(axis=1))
    assert miss_row.size
    s = stereo_support(full, np.ones(shape, np.float32), shape, outside=0.5)
    assert (s.ravel()[miss_row] == 0.0).all()


def test_fuse_cues_is_a_distribution_and_moves_the_container_probability() -> None:
    rng = np.random.default_rng(1)
    raw = rng.random((3, 6, 7)).astype(np.float32)
    probs = raw / raw.sum(axis=0)
    grip = np.zeros((6, 7), np.float32)
    grip[2:4, 2:4] = 1.0
    support = np.ones((6, 7), np.float32)
    support[0] = 0.0
    hand = np.zeros((6, 7), bool)
    hand[5, :3] = True
    c = CueParams(grip_gain=3.0, stereo_floor=0.2, hand_suppress=0.8)
    out = fuse_cues(probs, grip, support, c, hand)
    assert np.allclose(out.sum(axis=0), 1, atol=1e-5) and out.min() >= -1e-6
    assert np.allclose(out[1:, 0], 0.2 * probs[1:, 0], atol=1e-5)  # unsupported row
    assert (out[1, 2:4, 2:4] > probs[1, 2:4, 2:4]).all()  # container boosted at the grip
    odds = lambda q: q / (1 - q)  # noqa: E731
    assert np.allclose(odds(out[1, 2:4, 2:4]), 4 * odds(probs[1, 2:4, 2:4]), rtol=1e-3)
    # the jug keeps its share of what is not container there
    assert np.allclose(out[2, 2:4, 2:4] / (1 - out[1, 2:4, 2:4]),
                       probs[2, 2:4, 2:4] / (1 - probs[1, 2:4, 2:4]), rtol=1e-4)
    assert np.allclose(out[1, 5, :3], 0.2 * probs[1, 5, :3], atol=1e-6)  # hand pixels
    assert np.allclose(out[:, 4, 5:], probs[:, 4, 5:], atol=1e-6)  # untouched elsewhere
    assert np.array_equal(fuse_cues(probs, None, None, c), probs)


def test_the_hand_on_the_jug_does_not_pull_the_container() -> None:
    """Two hands: the right one grips a blob the network calls jug, the left one a blob it
    calls container; only the left one's grip reaches the container."""
    shape, scale = (40, 60), 4
    probs = np.zeros((3, *shape), np.float32)
    probs[0] = 1.0
    probs[:, 10:22, 8:16] = np.array([0.1, 0.1, 0.8], np.float32)[:, None, None]  # jug
    probs[:, 12:26, 40:48] = np.array([0.3, 0.6, 0.1], np.float32)[:, None, None]  # cup
    jug_hand = gripping_hand((12 * 4.0, 16 * 4.0), 30.0)
    cup_hand = gripping_hand((44 * 4.0, 19 * 4.0), 30.0)
    g = grip_priors(np.stack([jug_hand, cup_hand]), shape, scale)
    w = holding_weights(probs, g)
    assert w[0] < 0.3 and w[1] > 0.7  # 0.1 / 0.9 and 0.6 / 0.7 of the blobs, with ε
    grip = container_grip(probs, np.stack([jug_hand, cup_hand]), scale)
    assert grip[10:22, 8:16].max() < 0.3 and grip[12:26, 40:48].max() > 0.7
    # a grip on nothing the network sees (a clear glass it misses) counts half
    empty = np.zeros((3, *shape), np.float32)
    empty[0] = 1.0
    assert holding_weights(empty, g) == pytest.approx([0.5, 0.5])


def test_hand_pixels_are_the_bones_not_the_hull() -> None:
    kp = np.full((21, 2), np.nan)
    kp[0] = (100, 100)  # wrist; index finger along y = 60, middle finger along y = 100
    kp[5:9] = [(140, 60), (153, 60), (166, 60), (180, 60)]
    kp[9:13] = [(140, 100), (153, 100), (166, 100), (180, 100)]
    m = hand_pixels(kp[None], (60, 80), scale=4)
    assert m[25, 40] and m[15, 40]  # on the bones (full-res (160, 100) and (160, 60))
    assert not m[20, 42]  # between two fingers: not the hand's own pixels
    assert not hand_pixels(np.full((1, 21, 2), np.nan), (60, 80), 4).any()


def test_parse_cues() -> None:
    assert parse_cues("hands, stereo") == {"hands", "stereo"}
    assert parse_cues("none") == frozenset() and parse_cues("") == frozenset()
    with pytest.raises(ValueError, match="unknown cue"):
        parse_cues("hands,colour")


def test_cues_on_a_sample_recording_ground_truth() -> None:
    """On the demo sample (real calibration, true masks at the network's resolution): the
    true container and jug pixels are supported by the other view, most of the image is
    not, and the grip of the true hand keypoints lies on the held container."""
    from perception.recording import open_recording

    path = SAMPLES / "demo"
    if not any(path.glob("*/rgb/*_c1.mp4")):
        pytest.skip("sample recording not present")
    rec = open_recording(path)
    gt = rec.ground_truth(masks=True)
    assert gt is not None
    scale = 2  # 640×360 → 320×180
    shape = (rec.height_px // scale, rec.width_px // scale)
    projs = (rec.calibrations[0].projection, rec.calibrations[1].projection)
    cue = StereoCue.build(projs, shape, scale)
    f = 150  # the container is held up by the person
    low = []
    for v in range(2):
        m = (gt.container_masks[f, v] | gt.jug_masks[f, v])
        low.append(m.reshape(shape[0], scale, shape[1], scale).mean(axis=(1, 3))
                   .astype(np.float32))
    s1 = stereo_support(cue.lookups[0], low[1], shape)  # every pixel, not only the active
    s2 = stereo_support(cue.lookups[1], low[0], shape)
    a1, _ = cue.supports((low[0], low[1]))
    assert np.array_equal(a1[low[0] >= 0.02], s1[low[0] >= 0.02])
    for s, m in ((s1, low[0]), (s2, low[1])):
        assert np.median(s[m > 0.5]) > 0.9
        assert (s > 0.5).mean() < 0.5  # the epipolar check rules out most of the frame
    # the hand that holds the container: its grip prior is high on the container's pixels
    hands = gt.hands_px[f, 0]  # (2 hands, 21, 2) view 1
    cont = gt.container_masks[f, 0].reshape(shape[0], scale, shape[1], scale).any(axis=(1, 3))
    best = max(float(grip_prior(h[None], shape, scale)[cont].max()) for h in hands)
    assert best > 0.6
    # the combiner turns it into probabilities and candidates on both views
    segs = [Segmentation(np.stack([1 - m, m * 0.9, m * 0.1]).astype(np.float32), scale,
                         (rec.height_px, rec.width_px), ()) for m in low]
    out = CueCombiner(frozenset({"hands", "stereo"}), projs).apply(
        segs, (gt.hands_px[f, 0], gt.hands_px[f, 1]))
    assert len(out) == 2 and out[0].candidates
    assert np.allclose(out[0].probs.sum(axis=0), 1, atol=1e-5)
