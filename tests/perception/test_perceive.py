"""perceive on the tiny recording: estimates, every stage in both logs, GT beside, determinism."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from perception.perceive import PerceptionConfig, container_orientation, scaled_projection
from perception.perceive_log import perceive_to_dir
from replay import schema
from replay.dataset import RecordingPaths
from replay.estimates import Estimates
from replay.log import read_episode
from tests.perception.conftest import N_FRAMES, PROFILE, centroids

HANDOVER = Path(sys.executable).with_name("handover")


@pytest.fixture(scope="module")
def perceived(tiny_recording: RecordingPaths, tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("perceive")
    res, path = perceive_to_dir(tiny_recording.root, out, PerceptionConfig(masks="gt"),
                                progress=False)  # fmt: skip
    return res, path, out


def test_estimates_are_accurate_on_the_tiny_recording(perceived) -> None:  # type: ignore[no-untyped-def]
    res, path, _ = perceived
    est = Estimates.load(path)
    assert est.n_frames == N_FRAMES and est.source == "vision"
    err = np.linalg.norm(est.centroid_raw_m - centroids(), axis=1)
    assert np.median(err) < 0.005
    assert abs(est.width_max_m - 2 * PROFILE[:, 1].max()) / (2 * PROFILE[:, 1].max()) < 0.10
    assert abs(est.height_m - 0.119) / 0.119 < 0.10
    assert est.shape_points_m.shape[0] > 100 and est.extra["lode_runs"] >= 1
    assert est.container_mass_kg == pytest.approx(0.010)  # catalog mass of C1
    np.testing.assert_allclose(est.filling_probs.sum(axis=1), 1.0)


@pytest.mark.parametrize("fmt", ["mcap", "rrd"])
def test_every_stage_is_logged_with_ground_truth(perceived, fmt: str) -> None:  # type: ignore[no-untyped-def]
    _, _, out = perceived
    ep = read_episode(out / f"perception.{fmt}", include_heavy=True)
    want = [
        schema.entity(schema.CAMERA, view="view1").path,
        schema.entity(schema.CAMERA_VIDEO, view="view2").path,
        schema.entity(schema.CONTAINER_MASK, view="view1").path,
        schema.entity(schema.CONTAINER_BOX, view="view2").path,
        schema.entity(schema.HAND_KEYPOINTS_2D, view="view1", side="left").path,
        schema.entity(schema.HAND_KEYPOINTS_RAW, side="right").path,
        schema.entity(schema.HAND_KEYPOINTS, side="left").path,
        schema.CONTAINER_CENTROID_RAW.path, schema.CONTAINER_CENTROID.path,
        schema.CONTAINER_POSE.path, schema.CONTAINER_SHAPE.path, schema.CONTAINER_DIMENSIONS.path,
        schema.entity(schema.FILLING_PROBS_VIEW, view="view1").path, schema.FILLING_PROBS.path,
        schema.FILLING_DECISION.path, schema.MASS_ESTIMATE.path,
        schema.GT_CONTAINER_POSE.path, schema.entity(schema.GT_CONTAINER_MASK, view="view1").path,
        schema.GT_JUG_POSE.path, schema.GT_JUG_MESH.path,  # the jug drawn at its true pose
    ]  # fmt: skip
    missing = [p for p in want if p not in ep.channels]
    assert not missing
    video = ep.channels[schema.entity(schema.CAMERA_VIDEO, view="view1").path]
    assert len(video.values) == N_FRAMES and isinstance(video.values[0], bytes)
    cen = ep.channels[schema.CONTAINER_CENTROID_RAW.path]
    assert len(cen.frames) == N_FRAMES
    assert ep.metadata["recording_id"] == "C1/s0_fi3_fu2_b0_l0"


def test_perception_is_deterministic(tiny_recording: RecordingPaths, tmp_path: Path) -> None:
    cfg = PerceptionConfig(masks="gt", max_frames=6)
    a, _ = perceive_to_dir(tiny_recording.root, tmp_path / "a", cfg, formats=(), progress=False)
    b, _ = perceive_to_dir(tiny_recording.root, tmp_path / "b", cfg, formats=(), progress=False)
    for name in ("centroid_m", "hands_raw_m", "shape_points_m", "filling_probs"):
        np.testing.assert_array_equal(getattr(a.estimates, name), getattr(b.estimates, name))


def test_perceive_command_and_bad_input(tiny_recording: RecordingPaths, tmp_path: Path) -> None:
    ok = subprocess.run([HANDOVER, "perceive", str(tiny_recording.video(1)), "--out",
                         str(tmp_path), "--masks", "gt", "--no-log", "--no-progress"],
                        capture_output=True, text=True, timeout=120)  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    assert "width" in ok.stdout and (tmp_path / "estimates.npz").exists()
    bad = subprocess.run([HANDOVER, "perceive", str(tmp_path / "nope.mp4"), "--out",
                          str(tmp_path)], capture_output=True, text=True, timeout=60)  # fmt: skip
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and bad.stderr.count("\n") == 1


def test_scaled_projection_maps_low_res_pixel_centres() -> None:
    p = np.hstack([np.diag([500.0, 500.0, 1.0]), np.array([[0.0], [0.0], [1.0]])])
    x = np.array([0.01, 0.02, 0.0, 1.0])
    full = p @ x
    low = scaled_projection(p, 4) @ x
    u_full, u_low = full[0] / full[2], low[0] / low[2]
    assert u_low == pytest.approx((u_full + 0.5) / 4 - 0.5)


def test_container_orientation_follows_the_holding_hand() -> None:
    t = 5
    hand = np.zeros((21, 3))
    for f in range(5):
        for j in range(4):
            hand[1 + 4 * f + j] = [0.02 * (f - 2), 0.03 + 0.02 * j, 0.0]
    hands = np.full((t, 2, 21, 3), np.nan)
    rot = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])  # 90° about z at the last frame
    for f in range(t):
        hands[f, 1] = hand @ (rot.T if f == t - 1 else np.eye(3))
    cen = np.zeros((t, 3))
    q = container_orientation(cen, hands, 0.15)
    np.testing.assert_allclose(q[0], [0, 0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(abs(q[-1, 2]), np.sin(np.pi / 4), atol=1e-6)


def test_hands_clear_of_box() -> None:
    from perception.perceive import hands_clear_of_box

    kp = np.full((2, 2, 21, 3), np.nan)
    boxes = np.array([[100.0, 100, 150, 200], [300, 100, 350, 200]])
    assert hands_clear_of_box(kp, boxes)
    kp[1, 0, 5] = [320.0, 150.0, 0.9]
    assert not hands_clear_of_box(kp, boxes)


def test_fine_box_is_the_box_of_the_full_frame_fine_mask() -> None:
    """``fine_box`` works on the mask's region only; it gives the box of the full-frame
    upsampled mask (``ContainerMasker.fine_masks``' computation), bit for bit, wherever the mask
    is (inside, at the borders) and at odd frame sizes."""
    import cv2

    from perception.container_masks import fine_box

    rng = np.random.default_rng(4)
    kernel = np.ones((3, 3), np.uint8)
    for trial in range(60):
        scale = int(rng.choice([2, 4]))
        h, w = (720, 1280) if trial % 3 else (int(rng.integers(40, 200)) * scale - 1,
                                               int(rng.integers(40, 300)) * scale - 3)
        ph, pw = -(-h // scale), -(-w // scale)
        prob = cv2.GaussianBlur(rng.random((ph, pw)).astype(np.float32), (0, 0), 2.0)
        prob = (prob - prob.min()) / (prob.max() - prob.min())
        mask = np.zeros((ph, pw), bool)
        y0, x0 = int(rng.integers(0, ph - 5)), int(rng.integers(0, pw - 5))
        if trial % 5 == 0:
            y0, x0 = 0, pw - 8  # on the border
        mask[y0 : y0 + int(rng.integers(3, 40)), x0 : x0 + int(rng.integers(3, 30))] = True
        thr = float(rng.uniform(0.3, 0.6))
        big = cv2.resize(prob, (pw * scale, ph * scale), interpolation=cv2.INTER_LINEAR)[:h, :w]
        region = cv2.dilate(mask.astype(np.uint8), kernel)
        region = np.repeat(np.repeat(region, scale, axis=0), scale, axis=1)[:h, :w]
        fine = (big > thr) & region.astype(bool)
        got = fine_box(prob, mask, scale, (h, w), thr)
        if not fine.any():
            assert got is None
            continue
        rows, cols = np.flatnonzero(fine.any(axis=1)), np.flatnonzero(fine.any(axis=0))
        np.testing.assert_array_equal(got, [cols[0], rows[0], cols[-1] + 1, rows[-1] + 1])


def test_decoded_ahead_keeps_order_errors_and_stops_when_closed() -> None:
    """Frames decoded in a worker thread come in order; an error of the decoder is raised
    at its place; closing the consumer early stops the worker (and closes the decoder)."""
    import threading

    from perception.perceive import decoded_ahead
    from replay.errors import InputError

    def frames(n: int, fail_at: int | None = None, closed: list[bool] | None = None):  # type: ignore[no-untyped-def]
        try:
            for i in range(n):
                if i == fail_at:
                    raise InputError("broken video")
                yield i
        finally:
            if closed is not None:
                closed.append(True)

    assert list(decoded_ahead(frames(50), 2)) == list(range(50))
    got = []
    with pytest.raises(InputError, match="broken video"):
        for i in decoded_ahead(frames(10, fail_at=3), 2):
            got.append(i)
    assert got == [0, 1, 2]
    closed: list[bool] = []
    gen = decoded_ahead(frames(10_000, closed=closed), 2)
    assert next(gen) == 0
    gen.close()
    assert closed == [True]
    assert not [t for t in threading.enumerate() if t.name == "decode"]
