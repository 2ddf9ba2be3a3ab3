"""Rendering one view of one frame with PyBullet's CPU renderer (TinyRenderer).

The static set (table, walls, person's torso) is rendered once per view and
recording (:func:`render_background`); per frame only the moving bodies are
rendered (a separate PyBullet client) and composited over it by depth, which
is exactly what one render of everything would give (no shadows) at a third
of the cost. Per view and frame: one such render (colour, depth,
segmentation: exact masks). TinyRenderer ignores alpha, so a transparent container is composited:
a second render of only the container's bounding box (an off-centre crop of
the same camera) with the container hidden shows what is behind the glass
(its filling, the hand's far fingers, the table) and is blended with the
glass colour; water gets a third crop render without the water so it is
see-through too. The silhouette edge of the glass is kept more opaque, as
real glass edges look.

Ground-truth masks: container = container + filling pixels of the full
render; jug = jug pixels. Keypoint visibility: in frame and not behind the
jug, an opaque container or the filling (depth test against the renders).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from replay.calibration import CameraCalibration
from sim.synth import looks
from sim.synth.cameras import (
    crop_intrinsics,
    linear_depth_m,
    pybullet_projection_matrix,
    pybullet_view_matrix,
)
from sim.synth.scene import SceneBodies, hide, restore

FloatArray = NDArray[np.float64]
UInt8Image = NDArray[np.uint8]

LIGHTS = (
    dict(
        lightDirection=[0.4, 0.9, 1.6],
        lightColor=[1.0, 1.0, 0.97],
        lightAmbientCoeff=0.55,
        lightDiffuseCoeff=0.45,
        lightSpecularCoeff=0.08,
    ),  # fmt: skip
    dict(
        lightDirection=[-0.8, 0.5, 1.2],
        lightColor=[1.0, 0.93, 0.82],
        lightAmbientCoeff=0.45,
        lightDiffuseCoeff=0.55,
        lightSpecularCoeff=0.12,
    ),  # fmt: skip
)
"""TinyRenderer light settings for CCM's lighting l0 and l1."""


@dataclasses.dataclass(frozen=True)
class ViewRender:
    """One rendered view: ``rgb`` (H, W, 3) uint8, boolean masks, keypoint projections."""

    rgb: UInt8Image
    container_mask: NDArray[np.bool_]
    jug_mask: NDArray[np.bool_]
    hands_px: FloatArray  # (2, 21, 2)
    hands_visible: NDArray[np.bool_]  # (2, 21)
    jug_occlusion: float  # fraction of the container's projected points hidden by the jug
    person_mask: NDArray[np.bool_] | None = None  # hands and arms (moving person parts)


def _render(
    client: int, cam: CameraCalibration, lighting: int, k: FloatArray, w: int, h: int
) -> tuple[UInt8Image, FloatArray, NDArray[np.int32]]:
    view = pybullet_view_matrix(cam.camera_from_world)
    proj = pybullet_projection_matrix(k, w, h)
    out = p.getCameraImage(w, h, view, proj, renderer=p.ER_TINY_RENDERER, shadow=0,
                           physicsClientId=client, **LIGHTS[lighting % 2])  # fmt: skip
    rgba = np.asarray(out[2], np.uint8).reshape(h, w, 4)
    depth = linear_depth_m(np.asarray(out[3], np.float64).reshape(h, w))
    seg = np.asarray(out[4], np.int32).reshape(h, w)
    return rgba[..., :3], depth, seg


@dataclasses.dataclass(frozen=True)
class Background:
    """The static set rendered once for one view: ``rgb`` (H, W, 3), ``depth_m`` (H, W)."""

    rgb: UInt8Image
    depth_m: FloatArray


def render_background(bodies: SceneBodies, cam: CameraCalibration, lighting: int) -> Background:
    """Render the static set of ``bodies`` in one view (done once per recording and view)."""
    rgb, depth, _ = _render(bodies.static_client, cam, lighting, cam.k, cam.width_px,
                            cam.height_px)  # fmt: skip
    return Background(rgb.copy(), depth)


def _over(
    rgb: UInt8Image,
    depth: FloatArray,
    seg: NDArray[np.int32],
    bg: Background,
    x0: int = 0,
    y0: int = 0,
) -> tuple[UInt8Image, FloatArray, NDArray[np.int32]]:
    """Composite a render of the moving bodies over the background (z test per pixel).
    Background pixels get segmentation -2. ``x0, y0``: the crop's offset in the image."""
    h, w = seg.shape
    bg_rgb = bg.rgb[y0 : y0 + h, x0 : x0 + w]
    bg_depth = bg.depth_m[y0 : y0 + h, x0 : x0 + w]
    front = (seg >= 0) & (depth < bg_depth)
    out_rgb = np.where(front[..., None], rgb, bg_rgb)
    out_depth = np.where(front, depth, bg_depth)
    out_seg = np.where(front, seg, -2).astype(np.int32)
    return out_rgb, out_depth, out_seg


def _crop_render(
    bodies: SceneBodies,
    cam: CameraCalibration,
    lighting: int,
    k: FloatArray,
    w: int,
    h: int,
    background: Background | None,
    x0: int,
    y0: int,
) -> tuple[UInt8Image, FloatArray, NDArray[np.int32]]:
    """Render a crop of the moving bodies, over the background when there is one."""
    rgb, depth, seg = _render(bodies.client, cam, lighting, k, w, h)
    if background is not None:
        return _over(rgb, depth, seg, background, x0, y0)
    return rgb, depth, np.where(np.isin(seg, bodies.moving_ids), seg, -2).astype(np.int32)


def _bbox(mask: NDArray[np.bool_], pad: int) -> tuple[int, int, int, int] | None:
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (max(int(cols[0]) - pad, 0), max(int(rows[0]) - pad, 0),
            min(int(cols[-1]) + pad + 1, w), min(int(rows[-1]) + pad + 1, h))  # fmt: skip


def _edge(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    inner = mask.copy()
    inner[1:] &= mask[:-1]
    inner[:-1] &= mask[1:]
    inner[:, 1:] &= mask[:, :-1]
    inner[:, :-1] &= mask[:, 1:]
    return mask & ~inner


def camera_depth_m(cam: CameraCalibration, points_m: FloatArray) -> FloatArray:
    """Depth along the optical axis of world points (N, 3), m."""
    cfw = cam.camera_from_world
    depth: FloatArray = np.asarray(points_m, np.float64) @ cfw[2, :3] + cfw[2, 3]
    return depth


def render_view(
    bodies: SceneBodies,
    cam: CameraCalibration,
    lighting: int,
    hands_m: FloatArray,
    container_points_world_m: FloatArray,
    background: Background | None = None,
) -> ViewRender:
    """Render the current scene pose in one view; ``hands_m`` (2, 21, 3) world keypoints,
    ``container_points_world_m`` (N, 3).

    ``background``: the static set pre-rendered for this camera (when the scene was
    built with a separate static client); None renders it now (one pass when the
    static set shares the client, else a render of each client composited)."""
    c = bodies.client
    w, h = cam.width_px, cam.height_px
    if background is None and bodies.static_client != c:
        background = render_background(bodies, cam, lighting)
    if background is None:
        rgb, depth, seg = _render(c, cam, lighting, cam.k, w, h)
        # one-pass scene: the static set shares the client; treat it as background (-2)
        seg = np.where(np.isin(seg, bodies.moving_ids), seg, -2).astype(np.int32)
    else:
        rgb, depth, seg = _over(*_render(c, cam, lighting, cam.k, w, h), background)
    rgb = rgb.copy()
    fill_ids = [b for b in bodies.fillings if b >= 0]
    is_glass = seg == bodies.container
    container_mask = is_glass | np.isin(seg, fill_ids)
    jug_mask = seg == bodies.jug
    behind_seg = behind_depth = None
    box = _bbox(is_glass, 2) if bodies.transparent else None
    if box is not None:
        x0, y0, x1, y1 = box
        kc = crop_intrinsics(cam.k, x0, y0)
        saved = hide(bodies, [bodies.container])
        b_rgb, b_depth, b_seg = _crop_render(bodies, cam, lighting, kc, x1 - x0, y1 - y0,
                                             background, x0, y0)  # fmt: skip
        if bodies.water and fill_ids:
            water_in = np.isin(b_seg, fill_ids)
            if water_in.any():
                saved_w = hide(bodies, fill_ids)
                w_rgb, _, _ = _crop_render(bodies, cam, lighting, kc, x1 - x0, y1 - y0,
                                           background, x0, y0)  # fmt: skip
                restore(bodies, fill_ids, saved_w)
                a = looks.WATER_ALPHA
                mix = a * b_rgb[water_in] + (1 - a) * w_rgb[water_in]
                b_rgb = b_rgb.copy()
                b_rgb[water_in] = mix.astype(np.uint8)
        restore(bodies, [bodies.container], saved)
        glass = is_glass[y0:y1, x0:x1]
        alpha = np.where(_edge(glass), bodies.look.edge_alpha, bodies.look.alpha)[glass]
        front = rgb[y0:y1, x0:x1][glass].astype(np.float64)
        back = b_rgb[glass].astype(np.float64)
        patch = rgb[y0:y1, x0:x1]
        patch[glass] = np.clip(alpha[:, None] * front + (1 - alpha[:, None]) * back, 0, 255).astype(
            np.uint8
        )
        behind_seg = np.full_like(seg, -1)
        behind_seg[y0:y1, x0:x1] = b_seg
        behind_depth = np.full_like(depth, np.inf)
        behind_depth[y0:y1, x0:x1] = b_depth

    # keypoints: projection and visibility
    flat = np.asarray(hands_m, float).reshape(-1, 3)
    uv = cam.project(flat)
    z = camera_depth_m(cam, flat)
    finite = np.all(np.isfinite(uv), axis=1)
    px = np.full(uv.shape, -1, np.int64)
    px[finite] = np.round(uv[finite]).astype(np.int64)
    inside = finite & (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0)
    inside &= (px[:, 1] < h) & (z > 0)
    visible = inside.copy()
    occluders = [bodies.jug, *fill_ids] + ([] if bodies.transparent else [bodies.container])
    idx = np.flatnonzero(inside)
    if idx.size:
        u, v = px[idx, 0], px[idx, 1]
        blocked = np.isin(seg[v, u], occluders) & (depth[v, u] < z[idx] - 0.01)
        if behind_seg is not None and behind_depth is not None:
            glass_px = seg[v, u] == bodies.container
            b_block = np.isin(behind_seg[v, u], [bodies.jug, *fill_ids]) & (
                behind_depth[v, u] < z[idx] - 0.01
            )
            blocked |= glass_px & b_block
        visible[idx] = ~blocked
    # how much of the container the jug hides (points on the near side of the surface)
    cp = np.asarray(container_points_world_m, float)
    cuv = cam.project(cp)
    cz = camera_depth_m(cam, cp)
    ok = np.all(np.isfinite(cuv), axis=1)
    cu = np.round(cuv[ok]).astype(np.int64)
    inb = (cu[:, 0] >= 0) & (cu[:, 0] < w) & (cu[:, 1] >= 0) & (cu[:, 1] < h)
    occl = 0.0
    if inb.any():
        cu = cu[inb]
        hidden = (seg[cu[:, 1], cu[:, 0]] == bodies.jug) & (depth[cu[:, 1], cu[:, 0]] < cz[ok][inb])
        occl = float(hidden.mean())
    return ViewRender(
        rgb=rgb,
        container_mask=container_mask,
        jug_mask=jug_mask,
        hands_px=uv.reshape(2, -1, 2),
        hands_visible=visible.reshape(2, -1),
        jug_occlusion=occl,
        person_mask=np.isin(seg, [*sorted(bodies.hand_ids), *bodies.forearms,
                                  *bodies.upper_arms]),
    )
