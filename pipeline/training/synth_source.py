"""Training samples rendered with the synthetic-recordings generator itself.

Uses the generator's own scene, motion and renderer (:mod:`sim.synth`), so
training pixels look exactly like the recordings perception will see:
random container, filling, scenario and motion parameters
(``sim.synth.motion.sample_params``), random frames of that motion, both
CCM-like views. Two products:

- :func:`synth_crops` — renders only a window of the full 1280×720 view
  around the container (cheap), cropped around the rendered container mask
  like inference crops the tracked box; label from the *current* filling
  level of the frame (the filling rises while pouring): the nearest of
  0 / 50 % / 90 % within 0.1, otherwise the frame is skipped; opaque
  containers are *unknown*;
- :func:`synth_frames` — whole views at 1/4 resolution (320×180) with
  labels 0 background, 1 container, 2 jug, for the segmentation network.

Deterministic for a seed.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from perception.filling.model import CROP_PX, square_crop
from pipeline.training.filling_dataset import CropSet, _plan, box_of, jitter_box
from replay.calibration import CameraCalibration
from replay.containers import CONTAINERS, filling_class
from replay.schema import FILLING_CLASSES

if TYPE_CHECKING:  # the simulator is imported when a scene is rendered
    from sim.synth.motion import Motion
    from sim.synth.scene import SceneBodies

FULL_W, FULL_H = 1280, 720


def frame_label(container_id: str, filling: str, level_now: float) -> int | None:
    """Class index of a frame whose current filling level is ``level_now``; None when the
    level is between classes (mid-pour)."""
    if not CONTAINERS[container_id].transparent:
        return FILLING_CLASSES.index("unknown")
    if filling == "none" or level_now < 0.1:
        return FILLING_CLASSES.index("empty")
    for target in (0.5, 0.9):
        if abs(level_now - target) <= 0.1:
            return FILLING_CLASSES.index(filling_class(filling, target))
    return None


def _scenes(n_scenes: int, seed: int, containers: tuple[str, ...]
            ) -> Iterator[tuple[str, str, float, int, np.random.Generator]]:
    rng = np.random.default_rng(seed)
    for i, (cid, ft, lv) in enumerate(_plan(n_scenes, rng, containers)):
        yield cid, ft, lv, 1 + (i // 8) % 2, np.random.default_rng([seed, i])


def _window_camera(cam: CameraCalibration, centre_m: NDArray[np.float64], scale: float,
                   size: int, rng: np.random.Generator) -> CameraCalibration:
    """A camera rendering a ``size``² window of ``cam``'s view (at ``scale`` of its
    resolution) centred near the projection of ``centre_m``."""
    from replay.calibration import from_extrinsics
    from sim.synth.cameras import crop_intrinsics, intrinsics

    k = intrinsics(int(FULL_W * scale), int(FULL_H * scale))
    cfw = cam.camera_from_world
    pc = cfw[:3, :3] @ centre_m + cfw[:3, 3]
    u = k @ pc
    ux, uy = u[0] / u[2] + rng.normal(0, 3), u[1] / u[2] + rng.normal(0, 3)
    kc = crop_intrinsics(k, int(ux - size / 2), int(uy - size / 2))
    return from_extrinsics(kc, cfw[:3, :3], cfw[:3, 3], size, size)


def _render_scenes(n_scenes: int, seed: int, frames_per_scene: int, containers: tuple[str, ...],
                   progress: bool, desc: str
                   ) -> Iterator[tuple[str, str, float, int, SceneBodies, Motion,
                                       tuple[int, NDArray[np.float64]], np.random.Generator]]:
    """Yield (cid, filling, level_now, view, bodies, motion, frame, rng) posed scenes."""
    import pybullet as pb

    from replay.container_shape import container_shape, surface_points
    from sim.synth.motion import build_motion, sample_params
    from sim.synth.scene import build_render_scene, pose_scene

    with tempfile.TemporaryDirectory(prefix="handover_synthsrc_") as tmp:
        plan = list(_scenes(n_scenes, seed, containers))
        for cid, ft, lv, scenario, rng in tqdm(plan, desc=desc, disable=not progress,
                                               leave=False):
            client = pb.connect(pb.DIRECT)
            try:
                n_frames = 90
                params = sample_params(cid, scenario, ft, lv, n_frames, rng)
                motion = build_motion(params)
                shape = container_shape(cid)
                bodies = build_render_scene(client, shape, motion, int(rng.integers(2)), rng,
                                     Path(tmp) / f"s{cid}")
                pts = surface_points(shape)
                for f in sorted(rng.choice(n_frames, frames_per_scene, replace=False)):
                    pose_scene(bodies, motion, int(f))
                    cp = motion.container_pose[f]
                    world_pts = pts + cp[:3]
                    yield (cid, ft, float(motion.level[f]), int(rng.integers(2)), bodies,
                           motion, (int(f), world_pts), rng)
            finally:
                pb.disconnect(client)


def synth_crops(n_scenes: int, seed: int, frames_per_scene: int = 6, window_px: int = 128,
                containers: tuple[str, ...] = tuple(CONTAINERS), progress: bool = True,
                min_area_px: int = 80) -> CropSet:
    """Crops from the generator's renderer (see the module docstring)."""
    from sim.synth.cameras import ccm_views
    from sim.synth.render import render_view

    crops, labels, ids = [], [], []
    for cid, ft, level_now, _, bodies, motion, (f, pts), rng in _render_scenes(
            n_scenes, seed, frames_per_scene, containers, progress, "synth crops"):
        label = frame_label(cid, ft, level_now)
        if label is None:
            continue
        cams = ccm_views(FULL_W, FULL_H, rng.normal(0, 0.02, (2, 3)))
        for v in rng.permutation(2)[:1 + int(rng.random() < 0.5)]:
            scale = float(rng.uniform(0.45, 1.0))
            cam = _window_camera(cams[v], motion.container_pose[f, :3], scale, window_px, rng)
            out = render_view(bodies, cam, int(rng.integers(2)), motion.hands_m[f], pts)
            box = box_of(out.container_mask)
            if box is None or out.container_mask.sum() < min_area_px * scale * scale:
                continue
            rgb = np.ascontiguousarray(out.rgb[:, :, ::-1])
            crops.append(square_crop(rgb, jitter_box(box, rng)))
            labels.append(label)
            ids.append(cid)
    if not crops:
        return CropSet(np.zeros((0, CROP_PX, CROP_PX, 3), np.uint8), np.zeros(0, np.int64),
                       np.array([], dtype=str))
    return CropSet(np.stack(crops), np.array(labels, np.int64), np.array(ids))


def synth_frames(n_scenes: int, seed: int, frames_per_scene: int = 4, scale: int = 4,
                 containers: tuple[str, ...] = tuple(CONTAINERS), progress: bool = True
                 ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """Whole views at 1/``scale`` (BGR (N, h, w, 3)) and labels (N, h, w) 0/1/2."""
    import cv2

    from sim.synth.cameras import ccm_views
    from sim.synth.render import render_view

    w, h = FULL_W // scale, FULL_H // scale
    xs, ys = [], []
    for _, _, _, _, bodies, motion, (f, pts), rng in _render_scenes(
            n_scenes, seed, frames_per_scene, containers, progress, "synth frames"):
        cams = ccm_views(w, h, rng.normal(0, 0.02, (2, 3)))
        for v in range(2):
            out = render_view(bodies, cams[v], int(rng.integers(2)), motion.hands_m[f], pts)
            lab = np.zeros((h, w), np.uint8)
            lab[out.jug_mask] = 2
            lab[out.container_mask] = 1
            img = np.ascontiguousarray(out.rgb[:, :, ::-1])
            # cv2's stub returns MatLike; a blurred uint8 image is uint8
            img = cast(NDArray[np.uint8], cv2.GaussianBlur(img, (3, 3),
                                                           float(rng.uniform(0.2, 0.7))))
            xs.append(img)
            ys.append(lab)
    return np.stack(xs), np.stack(ys)
