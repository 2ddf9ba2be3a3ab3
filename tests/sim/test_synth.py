"""Synthetic recordings: real renders, real AV1 encode/decode, real calibration files.

A tiny dataset (320x180, 36 frames, two recordings) is generated once per
module in a temp folder; the checks are perception-free: ground truth
projected through the *written* calibration must land on the rendered masks.
"""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import binary_dilation
from scipy.spatial.transform import Rotation

from replay import schema
from replay.calibration import load_calibration
from replay.containers import CONTAINERS, total_mass_kg
from replay.dataset import (
    ANNOTATION_FIELDS,
    GroundTruth,
    list_recordings,
    read_annotations,
    resolve_recording,
)
from replay.jug import jug_mesh
from sim.synth.generate import RecordingSpec, generate_batch

CORSMAL = Path(__file__).resolve().parents[2].parent / "shared" / "corsmal"
SIZE = (320, 180)
FRAMES = 36
SPECS = [
    RecordingSpec("C1", 1, "rice", 0.5, case="clear_region"),
    RecordingSpec("C5", 2, "water", 0.9, case="clear_region"),
]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("synth")
    generate_batch(root, SPECS, SIZE, FRAMES, master_seed=3, progress=False)
    return root


def _world_points(gt: GroundTruth, frame: int) -> np.ndarray:
    pose = gt.container_pose[frame]
    return Rotation.from_quat(pose[3:]).apply(gt.container_points_m) + pose[:3]


def test_layout_and_annotations(dataset: Path) -> None:
    recs = list_recordings(dataset)
    assert [r.recording_id for r in recs] == ["C1/s0_fi2_fu1_b0_l0", "C5/s1_fi3_fu2_b0_l0"]
    rows = read_annotations(dataset)
    assert len(rows) == 2 and set(rows[0]) == set(ANNOTATION_FIELDS)
    for row in rows:
        spec = CONTAINERS[row["container_id"]]
        # m = m_C + lambda V rho, with the catalogue's capacity and density
        expected = (
            spec.mass_kg
            + row["filling_level"] * spec.capacity_ml * row["filling_density_g_per_ml"] / 1000.0
        )
        assert row["mass_kg"] == pytest.approx(expected, abs=1e-6)
        assert row["mass_kg"] == pytest.approx(
            total_mass_kg(spec, row["filling_type"], row["filling_level"]), abs=1e-6
        )
        assert row["n_frames"] == FRAMES and (row["width_px"], row["height_px"]) == SIZE
        assert 0 < row["handover_start_frame"] < FRAMES
        assert row["handover_hand"] in ("left", "right")
    assert {r["scenario"] for r in rows} == {1, 2}
    single = resolve_recording(recs[0].video(1))
    assert single == recs[0]


def _pyav_frames(path: Path) -> tuple[str, list[np.ndarray]]:
    import av

    with av.open(str(path)) as box:
        stream = box.streams.video[0]
        return stream.codec_context.name, [f.to_ndarray(format="bgr24") for f in box.decode(stream)]


def _opencv_frames(path: Path) -> list[np.ndarray]:
    import cv2

    cap = cv2.VideoCapture(str(path))
    frames = []
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                break
            frames.append(img)
    finally:
        cap.release()
    return frames


def test_videos_decode_to_expected_frames(dataset: Path) -> None:
    """The default codec is H.264, and OpenCV (what CORSMAL code reads video with) reads
    every frame, the same pixels as PyAV within the two decoders' colour conversion."""
    for rec in list_recordings(dataset):
        for cam in (1, 2):
            codec, frames = _pyav_frames(rec.video(cam))
            assert codec == "h264"
            assert len(frames) == FRAMES
            assert frames[0].shape == (SIZE[1], SIZE[0], 3)
            assert float(np.std(frames[0])) > 5.0  # a real picture, not a flat frame
            seen = _opencv_frames(rec.video(cam))
            assert len(seen) == FRAMES, f"{rec.video(cam)}: OpenCV read {len(seen)} frames"
            for i in (0, FRAMES // 2, FRAMES - 1):
                diff = np.abs(seen[i].astype(int) - frames[i].astype(int))
                assert diff.mean() < 2.0 and np.percentile(diff, 99) <= 8, (i, diff.mean())
            # frames differ from each other: OpenCV returns each frame, not one repeated
            assert np.abs(seen[0].astype(int) - seen[-1].astype(int)).mean() > 1.0


def test_av1_on_request_and_what_opencv_makes_of_it(tmp_path: Path) -> None:
    """``codec="av1"`` writes AV1 (PyAV decodes it); OpenCV's wheel reads no frame of it —
    why H.264 is the default."""
    from sim.synth.writer import VideoWriter

    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (64, 96, 3), dtype=np.uint8) for _ in range(5)]
    for codec in ("h264", "av1"):
        with VideoWriter(tmp_path / f"{codec}.mp4", 96, 64, codec) as vw:
            for img in images:
                vw.write(img)
        name, frames = _pyav_frames(tmp_path / f"{codec}.mp4")
        assert len(frames) == 5 and name in (("h264",) if codec == "h264" else
                                              ("libdav1d", "av1", "libaom-av1"))
    assert len(_opencv_frames(tmp_path / "h264.mp4")) == 5
    assert len(_opencv_frames(tmp_path / "av1.mp4")) < 5  # 0 with opencv-python-headless 4.13
    with pytest.raises(ValueError, match="codec"):
        VideoWriter(tmp_path / "x.mp4", 96, 64, "vp9")
    assert not list(tmp_path.glob("x.mp4*"))  # nothing half-written


def test_calibration_files_load_like_real_ccm(dataset: Path) -> None:
    rec = list_recordings(dataset)[0]
    for cam in (1, 2):
        with rec.calibration(cam).open("rb") as f:
            raw = pickle.load(f, encoding="latin1")
        assert isinstance(raw, list) and set(raw[0]) == {"rgb", "ir1", "ir2"}
        ext = raw[1]["rgb"]
        assert ext["rvec"].shape == (3, 3) and ext["tvec"].shape == (3, 1)
        np.testing.assert_allclose(
            ext["projMatrix"], raw[0]["rgb"] @ np.hstack([ext["rvec"], ext["tvec"]]), atol=1e-9
        )
        from_pickle = load_calibration(rec.calibration(cam))
        from_json = load_calibration(rec.calibration_json(cam))
        np.testing.assert_allclose(from_pickle.projection, from_json.projection, atol=1e-9)
        assert (from_json.width_px, from_json.height_px) == SIZE


@pytest.mark.skipif(not (CORSMAL / "calibration").is_dir(), reason="real CCM calibration absent")
def test_cameras_placed_like_ccm_views(dataset: Path) -> None:
    """Our views sit where CCM's view 1/2 sit: robot side, ~1-1.5 m, looking at the table."""
    rec = list_recordings(dataset)[0]
    for cam in (1, 2):
        real = load_calibration(CORSMAL / "calibration" / f"c{cam}_calib.pickle")
        ours = load_calibration(rec.calibration(cam))
        axis_real = real.world_from_camera[:3, 2]
        axis_ours = ours.world_from_camera[:3, 2]
        angle = np.degrees(np.arccos(np.clip(axis_real @ axis_ours, -1, 1)))
        assert angle < 25.0, f"view {cam} optical axis {angle:.1f} deg from CCM's"
        # both look across the table from +y, slightly down, from similar heights
        assert ours.center_m[1] > 0.5 and real.center_m[1] > 0.5
        assert abs(ours.center_m[2] - real.center_m[2]) < 0.35
        assert np.sign(ours.center_m[0] - 0.25) == np.sign(real.center_m[0] - 0.25)
        fx_scale = ours.k[0, 0] / SIZE[0] / (real.k[0, 0] / 1280)
        assert fx_scale == pytest.approx(1.0, abs=0.02)


def test_projected_container_points_land_on_mask(dataset: Path) -> None:
    """Frame 0 of scenario 1 (container alone on the table): >= 95 % of the true surface
    points projected with the written calibration fall on the rendered mask (1 px slack)."""
    rec = next(r for r in list_recordings(dataset) if r.stem.startswith("s0"))
    gt = GroundTruth.load(rec.ground_truth)
    for cam in (1, 2):
        cal = load_calibration(rec.calibration(cam))
        uv = np.round(cal.project(_world_points(gt, 0))).astype(int)
        mask = binary_dilation(gt.container_masks[0, cam - 1], iterations=1)
        h, w = mask.shape
        inb = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        assert inb.all()
        assert mask[uv[:, 1], uv[:, 0]].mean() >= 0.95
        # and the mask is not much larger than the projected shape
        ys, xs = np.nonzero(gt.container_masks[0, cam - 1])
        assert xs.min() >= uv[:, 0].min() - 2 and xs.max() <= uv[:, 0].max() + 2
        assert ys.min() >= uv[:, 1].min() - 2 and ys.max() <= uv[:, 1].max() + 2


def test_keypoints_project_and_visibility_matches_masks(dataset: Path) -> None:
    for rec in list_recordings(dataset):
        gt = GroundTruth.load(rec.ground_truth)
        for cam in (1, 2):
            cal = load_calibration(rec.calibration(cam))
            uv = cal.project(gt.hands_m.reshape(-1, 3)).reshape(gt.hands_px[:, cam - 1].shape)
            np.testing.assert_allclose(gt.hands_px[:, cam - 1], uv, atol=1e-6)
            vis = gt.hands_visible[:, cam - 1]
            px = np.round(uv).astype(int)
            h, w = gt.container_masks.shape[-2:]
            t_idx = np.broadcast_to(np.arange(gt.n_frames)[:, None, None], vis.shape)
            inb = (px[..., 0] >= 0) & (px[..., 0] < w) & (px[..., 1] >= 0) & (px[..., 1] < h)
            assert not (vis & ~inb).any()  # out of frame is never visible
            occluder = gt.jug_masks[:, cam - 1] | gt.container_masks[:, cam - 1]
            on_occ = occluder[t_idx[inb], px[..., 1][inb], px[..., 0][inb]]
            hidden = ~vis[inb]
            # a hidden in-frame keypoint is drawn under the jug/container/filling
            assert on_occ[hidden].mean() > 0.9 if hidden.any() else True
            assert vis.mean() > 0.3


def test_ground_truth_moves_smoothly_towards_the_robot(dataset: Path) -> None:
    for rec in list_recordings(dataset):
        gt = GroundTruth.load(rec.ground_truth, masks=False)
        c = gt.container_pose[:, :3]
        step = np.linalg.norm(np.diff(c, axis=0), axis=1)
        # minimum-jerk: no jumps (this short script moves fast, so only bounds are checked)
        assert step.max() < 0.12
        assert np.abs(np.diff(step)).max() < 0.6 * step.max()
        assert c[-1, 1] - c[0, 1] > 0.15  # handed over towards +y (the robot)
        np.testing.assert_allclose(np.linalg.norm(gt.container_pose[:, 3:], axis=1), 1.0)
        np.testing.assert_allclose(np.linalg.norm(gt.jug_pose[:, 3:], axis=1), 1.0)


def test_same_seed_same_ground_truth_and_resume(tmp_path: Path) -> None:
    spec = [RecordingSpec("C4", 1, "pasta", 0.9)]
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    generate_batch(a, spec, (160, 96), 12, master_seed=7, progress=False)
    # in worker processes, alongside another recording: same result
    two = [*spec, RecordingSpec("C2", 2, "none", 0.0)]
    generate_batch(b, two, (160, 96), 12, master_seed=7, workers=2, progress=False)
    generate_batch(c, spec, (160, 96), 12, master_seed=8, progress=False)
    ga, gb, gc = (
        GroundTruth.load(r.ground_truth)
        for r in (list_recordings(a)[0], list_recordings(b)[1], list_recordings(c)[0])
    )
    for name in GroundTruth.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(ga, name), getattr(gb, name), err_msg=name)
    assert not np.array_equal(ga.hands_m, gc.hands_m)
    assert read_annotations(a)[0] == read_annotations(b)[1]
    assert list_recordings(b)[1].container_id == "C4"
    # resumable: a complete recording is not regenerated
    rec = list_recordings(a)[0]
    before = rec.video(1).stat().st_mtime_ns
    generate_batch(a, spec, (160, 96), 12, master_seed=7, progress=False)
    assert rec.video(1).stat().st_mtime_ns == before
    assert not list(a.rglob("*.tmp"))


def test_cli_rejects_bad_arguments(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("handover")
    out = subprocess.run(
        [str(exe), "synth", "--out", str(tmp_path), "--containers", "C9"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert "C9" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("scenario", [1, 2])
@pytest.mark.parametrize("cid", sorted(CONTAINERS))
def test_full_length_motion_is_smooth(cid: str, scenario: int) -> None:
    """At the sample length (7 s) hands, jug and container move at human speeds."""
    from sim.synth.motion import build_motion, sample_params

    rng = np.random.default_rng(11)
    m = build_motion(sample_params(cid, scenario, "rice", 0.9, 210, rng, jug_crossing=True))
    for arr, limit in (
        (m.hands_m, 0.05),
        (m.container_pose[:, :3], 0.03),
        (m.jug_pose[:, :3], 0.04),
    ):
        step = np.linalg.norm(np.diff(arr, axis=0), axis=-1)
        assert step.max() < limit  # m per frame (1.5 m/s max for a hand)
    assert np.all(np.diff(m.level) >= 0) and m.level[-1] == pytest.approx(0.9)
    assert np.isfinite(m.stream_m).any() and m.crossing_view in (1, 2)


def test_gt_logs_written_and_verified(tmp_path: Path) -> None:
    """--gt-logs: the ground truth as .rrd + .mcap, readable and passing rerun's checks."""
    from replay.log import read_episode

    spec = [RecordingSpec("C2", 2, "none", 0.0)]
    generate_batch(tmp_path, spec, (160, 96), 10, master_seed=1, gt_logs=True, progress=False)
    rec = list_recordings(tmp_path)[0]
    gt = GroundTruth.load(rec.ground_truth)
    mcap = rec.ground_truth.with_suffix(".mcap")
    rrd = rec.ground_truth.with_suffix(".rrd")
    for path in (mcap, rrd):
        ep = read_episode(path, include_heavy=True)
        assert ep.metadata["recording_id"] == rec.recording_id
        keypoints = ep.channels["world/gt/hands/left/keypoints"].values
        np.testing.assert_allclose(keypoints, gt.hands_m[:, 0], atol=1e-5)
        assert len(ep.channels["world/cameras/view1/video"].values) == 10
        assert "world/cameras/view2/gt/container/mask" in ep.channels
        jug = ep.require(schema.GT_JUG_MESH).values[0]  # drawn at the jug's true pose
        np.testing.assert_array_equal(jug.triangles, jug_mesh().triangles)
    exe = Path(sys.executable).with_name("rerun")
    out = subprocess.run([str(exe), "rrd", "verify", str(rrd)], capture_output=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_transparent_glass_shows_its_filling(dataset: Path) -> None:
    """C5 (wine glass) fills with water during the pour: inside its mask the decoded video
    turns bluer from the first frame (empty) to the last (90 % water)."""
    import av

    rec = next(r for r in list_recordings(dataset) if r.container_id == "C5")
    gt = GroundTruth.load(rec.ground_truth)
    with av.open(str(rec.video(1))) as box:
        frames = [f.to_ndarray(format="rgb24").astype(float) for f in box.decode(video=0)]

    def blueness(f: int) -> float:
        mask = gt.container_masks[f, 0]
        px = frames[f][mask]
        return float(np.mean(px[:, 2] - 0.5 * (px[:, 0] + px[:, 1])))

    assert gt.container_masks[0, 0].sum() > 30 and gt.container_masks[-1, 0].sum() > 30
    assert blueness(FRAMES - 1) > blueness(0) + 5.0


def test_one_pass_and_composited_renders_are_identical() -> None:
    """The static set rendered once and composited by depth gives exactly the pixels,
    masks and visibilities of rendering everything in one pass (any camera)."""
    import pybullet as pb

    from replay.container_shape import container_shape, surface_points
    from sim.synth.cameras import ccm_views
    from sim.synth.motion import build_motion, sample_params
    from sim.synth.render import render_background, render_view
    from sim.synth.scene import build_render_scene, pose_scene

    motion = build_motion(sample_params("C5", 1, "water", 0.9, 60, np.random.default_rng(0)))
    shape = container_shape("C5")
    pts = surface_points(shape)
    cam = ccm_views(256, 144)[0]
    clients = [pb.connect(pb.DIRECT) for _ in range(3)]
    try:
        one = build_render_scene(clients[0], shape, motion, 0, np.random.default_rng(1))
        two = build_render_scene(clients[1], shape, motion, 0, np.random.default_rng(1),
                          static_client=clients[2])  # fmt: skip
        bg = render_background(two, cam, 0)
        for f in (0, 25, 40):
            pose_scene(one, motion, f)
            pose_scene(two, motion, f)
            world = pts + motion.container_pose[f, :3]
            a = render_view(one, cam, 0, motion.hands_m[f], world)
            b = render_view(two, cam, 0, motion.hands_m[f], world, bg)
            np.testing.assert_array_equal(a.rgb, b.rgb)
            np.testing.assert_array_equal(a.container_mask, b.container_mask)
            np.testing.assert_array_equal(a.jug_mask, b.jug_mask)
            np.testing.assert_array_equal(a.hands_visible, b.hands_visible)
    finally:
        for c in clients:
            pb.disconnect(c)
