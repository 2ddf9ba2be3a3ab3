"""Domain-randomised training data for the container/jug segmentation network.

Two parts, both seeded (explicit ``numpy.random.Generator``), pure apart from the
renderer:

- :func:`dr_frames` renders whole frames with the recording generator
  (:mod:`sim.synth`): one CCM-like side view (as the recordings) and one view from a
  random camera on the robot's side of the table (frontal, high, low, near, far),
  at 320×180, with labels 0 background, 1 container, 2 jug and 3 the person's
  hands and arms (3 is only used to keep them in front of a replaced background,
  and trains as background);
- :func:`augment` randomises one training patch the way real footage differs from
  our renders: the jug's look (white paper with dark tape, as CCM's real jug, or
  any colour), opaque containers' colour, the background (procedural walls, tables,
  clothes, chairs; never real images) — seen through the container's body too, as
  through a clear glass, sometimes — distractor shapes, zoom, white balance,
  exposure/gamma/saturation, blur (defocus and motion), sensor noise, chroma
  subsampling and JPEG blocking (a stand-in for H.264 artefacts).

>>> rng = np.random.default_rng(0)
>>> img = np.full((48, 64, 3), 128, np.uint8); lab = np.zeros((48, 64), np.uint8)
>>> lab[10:30, 20:40] = 1
>>> a, b = augment(img, lab, rng)
>>> a.shape, b.shape, a.dtype, int(b.max()) <= 2
((48, 64, 3), (48, 64), dtype('uint8'), True)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from pipeline.training.solids import SolidConfig, paste_jug, paste_negative, paste_solid
from pipeline.training.textures import (
    contact_shadow,
    procedural_texture,
    room_background,
    value_noise,
)
from replay.calibration import CameraCalibration

UInt8Image = NDArray[np.uint8]
PERSON = 3
"""Label of the person's hands and arms in rendered frames (trained as background)."""


@dataclass(frozen=True)
class AugmentConfig:
    """Probabilities and ranges of :func:`augment` (each step is drawn independently)."""

    p_jug_recolour: float = 0.7
    p_jug_white: float = 0.6
    p_container_recolour: float = 0.25
    p_background: float = 0.5
    p_see_through: float = 0.4  # with a new background: the container shows it through
    see_through: tuple[float, float] = (0.3, 0.8)  # how much of the new background shows
    p_distractors: float = 0.5
    zoom: tuple[float, float] = (0.7, 2.2)
    p_zoom: float = 0.6
    wb_gain: float = 0.25
    p_blur: float = 0.5
    p_motion_blur: float = 0.25
    noise_sigma: tuple[float, float] = (0.0, 8.0)
    p_jpeg: float = 0.6
    jpeg_quality: tuple[int, int] = (25, 90)


def _paste_shapes(img: NDArray[np.float32], keep: NDArray[np.bool_], rng: np.random.Generator,
                  n: int) -> None:
    """Draw ``n`` random distractor shapes (chair arms, boxes, blobs, cables) into ``img``
    except on ``keep`` pixels (in place)."""
    h, w = keep.shape
    for _ in range(n):
        m = np.zeros((h, w), np.uint8)
        kind = int(rng.integers(4))
        cx, cy = int(rng.integers(w)), int(rng.integers(h))
        if kind == 0:  # box
            bw, bh = int(rng.uniform(0.05, 0.4) * w), int(rng.uniform(0.05, 0.4) * h)
            cv2.rectangle(m, (cx - bw // 2, cy - bh // 2), (cx + bw // 2, cy + bh // 2), 1, -1)
        elif kind == 1:  # ellipse blob
            cv2.ellipse(m, (cx, cy), (int(rng.uniform(3, 0.25 * w)), int(rng.uniform(3, 0.25 * h))),
                        float(rng.uniform(0, 180)), 0, 360, 1, -1)
        elif kind == 2:  # thick bar (chair arm, table edge)
            ang = rng.uniform(0, np.pi)
            ln = rng.uniform(0.1, 0.6) * w
            dx, dy = np.cos(ang) * ln / 2, np.sin(ang) * ln / 2
            cv2.line(m, (int(cx - dx), int(cy - dy)), (int(cx + dx), int(cy + dy)), 1,
                     int(rng.integers(2, 9)))
        else:  # polygon
            pts = np.stack([cx + rng.normal(0, 0.1 * w, 5), cy + rng.normal(0, 0.1 * h, 5)], 1)
            cv2.fillPoly(m, [pts.astype(np.int32)], 1)
        sel = (m > 0) & ~keep
        if sel.any():
            img[sel] = procedural_texture(rng, h, w)[sel]


# ----------------------------------------------------------------------------- photometric
def _recolour(img: NDArray[np.float32], sel: NDArray[np.bool_], colour: NDArray[np.float32],
              ) -> None:
    """Replace the colour of ``sel`` pixels by ``colour`` keeping their relative shading."""
    if not sel.any():
        return
    lum = img[sel].mean(axis=1)
    shade = lum / max(float(np.percentile(lum, 90)), 1e-3)
    img[sel] = np.clip(colour[None, :] * shade[:, None], 0, 1)


def _tape(img: NDArray[np.float32], sel: NDArray[np.bool_], rng: np.random.Generator) -> None:
    """Dark tape strips on the ``sel`` region (CCM's jug is white paper with black tape)."""
    ys, xs = np.nonzero(sel)
    if xs.size < 20:
        return
    x0, x1, y0, y1 = xs.min(), xs.max() + 1, ys.min(), ys.max() + 1
    for _ in range(int(rng.integers(1, 4))):
        m = np.zeros(sel.shape, bool)
        if rng.random() < 0.5:
            yy = int(rng.integers(y0, y1))
            m[yy:yy + max(1, int((y1 - y0) * rng.uniform(0.05, 0.15))),
              int(rng.integers(x0, x1)):int(x1)] = True
        else:
            xx = int(rng.integers(x0, x1))
            m[int(rng.integers(y0, y1)):int(y1),
              xx:xx + max(1, int((x1 - x0) * rng.uniform(0.05, 0.2)))] = True
        img[m & sel] = rng.uniform(0.02, 0.15)


def _jpeg(img_u8: UInt8Image, quality: int) -> UInt8Image:
    ok, buf = cv2.imencode(".jpg", img_u8, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    return np.asarray(cv2.imdecode(buf, cv2.IMREAD_COLOR), np.uint8) if ok else img_u8


def _motion_kernel(rng: np.random.Generator) -> NDArray[np.float32]:
    n = int(rng.integers(3, 8))
    k = np.zeros((n, n), np.float32)
    ang = rng.uniform(0, np.pi)
    c = (n - 1) / 2
    for t in np.linspace(-c, c, 4 * n):
        k[int(round(c + t * np.sin(ang))), int(round(c + t * np.cos(ang)))] = 1
    kernel: NDArray[np.float32] = k / k.sum()
    return kernel


def augment(img_bgr: UInt8Image, labels: NDArray[np.uint8], rng: np.random.Generator,
            cfg: AugmentConfig = AugmentConfig()) -> tuple[UInt8Image, NDArray[np.uint8]]:
    """One domain-randomised copy of a BGR patch and its labels (0/1/2, and
    :data:`PERSON` which is kept in front of a new background and returned as 0)."""
    h, w = labels.shape
    img = np.asarray(img_bgr, np.float32) / 255.0
    lab = np.asarray(labels, np.uint8).copy()
    if rng.random() < cfg.p_zoom:  # zoom about a random point (objects bigger or smaller)
        z = float(np.exp(rng.uniform(np.log(cfg.zoom[0]), np.log(cfg.zoom[1]))))
        cx, cy = rng.uniform(0.3, 0.7) * w, rng.uniform(0.3, 0.7) * h
        m = np.array([[z, 0, (1 - z) * cx], [0, z, (1 - z) * cy]], np.float32)
        # cv2's stubs return MatLike: a warp keeps the dtype
        img = cast(NDArray[np.floating[Any]], cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR,
                                                             borderMode=cv2.BORDER_REFLECT))
        lab = cast(NDArray[np.uint8], cv2.warpAffine(lab, m, (w, h), flags=cv2.INTER_NEAREST,
                                                     borderMode=cv2.BORDER_REFLECT))
    jug, cont = lab == 2, lab == 1
    if jug.any() and rng.random() < cfg.p_jug_recolour:
        if rng.random() < cfg.p_jug_white:
            colour = np.full(3, rng.uniform(0.75, 1.0), np.float32) + rng.normal(0, 0.03, 3)
        else:
            colour = rng.uniform(0.05, 1.0, 3).astype(np.float32)
        _recolour(img, jug, np.clip(colour, 0, 1).astype(np.float32))
        if rng.random() < 0.6:
            _tape(img, jug, rng)
    if cont.any() and rng.random() < cfg.p_container_recolour:
        # opaque-looking container of another colour (a transparent one becomes opaque:
        # still a container)
        _recolour(img, cont, rng.uniform(0.05, 1.0, 3).astype(np.float32))
    keep = lab > 0
    if rng.random() < cfg.p_background:
        bg = room_background(rng, h, w)
        img = np.where(keep[..., None], img, bg)
        # a clear glass shows what is behind it: the new background through the body,
        # the outline (1 px band) kept — else the network learns "a glass is where the
        # old background is", which real footage never shows
        a = np.float32(rng.uniform(*cfg.see_through)) if cont.any() else np.float32(0)
        if cont.any() and rng.random() < cfg.p_see_through:
            body = cv2.erode(cont.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
            img[body] = a * bg[body] + (1 - a) * img[body]
    if rng.random() < cfg.p_distractors:
        _paste_shapes(img, keep, rng, int(rng.integers(1, 5)))
    lab[lab == PERSON] = 0
    # white balance, exposure, gamma, saturation
    img = img * (1 + rng.uniform(-cfg.wb_gain, cfg.wb_gain, 3)).astype(np.float32)
    img = img * rng.uniform(0.6, 1.4) + rng.uniform(-0.08, 0.08)
    img = np.clip(img, 0, 1) ** rng.uniform(0.7, 1.4)
    grey = img.mean(axis=2, keepdims=True)
    img = np.clip(grey + (img - grey) * rng.uniform(0.5, 1.5), 0, 1)
    if rng.random() < cfg.p_blur:
        img = cast(NDArray[np.floating[Any]],  # cv2's stub: MatLike; the dtype is kept
                   cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.3, 1.3))))
    if rng.random() < cfg.p_motion_blur:
        img = cast(NDArray[np.floating[Any]],  # cv2's stub: MatLike; ddepth -1 keeps it
                   cv2.filter2D(img, -1, _motion_kernel(rng)))
    out = np.clip(img * 255 + rng.normal(0, rng.uniform(*cfg.noise_sigma), img.shape), 0, 255)
    u8 = out.astype(np.uint8)
    if rng.random() < cfg.p_jpeg:
        if rng.random() < 0.5:  # 4:2:0 chroma subsampling as video codecs do
            ycc = cv2.cvtColor(u8, cv2.COLOR_BGR2YCrCb)
            small = cv2.resize(ycc[..., 1:], (max(1, w // 2), max(1, h // 2)),
                               interpolation=cv2.INTER_AREA)
            ycc[..., 1:] = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
            u8 = cast(NDArray[np.uint8],  # cv2's stub: MatLike; uint8 in, uint8 out
                      cv2.cvtColor(ycc, cv2.COLOR_YCrCb2BGR))
        u8 = _jpeg(u8, int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1)))
    return np.ascontiguousarray(u8), lab


# ----------------------------------------------------------------------------- rendering
def random_camera(width_px: int, height_px: int, rng: np.random.Generator
                  ) -> CameraCalibration:
    """A calibrated camera on the robot's side of the table at a random place (frontal to
    side-on, 0.6–1.5 m away, from table height to well above), looking near the action."""
    from replay.calibration import from_extrinsics
    from sim.synth.cameras import LOOK_AT_M, intrinsics, look_at_extrinsics

    az = rng.uniform(-1.0, 1.0)  # rad from the frontal direction (+y)
    dist = rng.uniform(0.6, 1.5)
    height = rng.uniform(0.05, 0.7)
    target = np.asarray(LOOK_AT_M) + rng.normal(0, [0.08, 0.06, 0.06])
    centre = np.array([dist * np.sin(az), target[1] + dist * np.cos(az), height])
    rot, t = look_at_extrinsics(centre, target)
    k = intrinsics(width_px, height_px)
    k[:2, :2] *= rng.uniform(0.8, 1.25)
    return from_extrinsics(k, rot, t, width_px, height_px)


def dr_frames(n_scenes: int, seed: int, frames_per_scene: int = 4, scale: int = 4,
              progress: bool = True) -> tuple[UInt8Image, NDArray[np.uint8]]:
    """Whole frames at 1/``scale`` of 1280×720, BGR (N, h, w, 3), and labels (N, h, w)
    0/1/2/3: per posed scene one CCM side view and one random view
    (:func:`random_camera`). Deterministic for a seed."""
    from pipeline.training.synth_source import FULL_H, FULL_W, _render_scenes
    from replay.containers import CONTAINERS
    from sim.synth.cameras import ccm_views
    from sim.synth.render import render_view

    w, h = FULL_W // scale, FULL_H // scale
    xs, ys = [], []
    for _, _, _, _, bodies, motion, (f, pts), rng in _render_scenes(
            n_scenes, seed, frames_per_scene, tuple(CONTAINERS), progress, "DR frames"):
        side = ccm_views(w, h, rng.normal(0, 0.02, (2, 3)))[int(rng.integers(2))]
        for cam in (side, random_camera(w, h, rng)):
            out = render_view(bodies, cam, int(rng.integers(2)), motion.hands_m[f], pts)
            lab = np.zeros((h, w), np.uint8)
            if out.person_mask is not None:
                lab[out.person_mask] = PERSON
            lab[out.jug_mask] = 2
            lab[out.container_mask] = 1
            img = np.ascontiguousarray(out.rgb[:, :, ::-1])
            xs.append(cv2.GaussianBlur(img, (3, 3), float(rng.uniform(0.2, 0.7))))
            ys.append(lab)
    return np.stack(xs), np.stack(ys)


# ----------------------------------------------------------------------------- studio photos
@dataclass(frozen=True)
class StudioConfig:
    """Probabilities and ranges of :func:`studio_patch`: a close-up product photo on a
    plain light background (each step drawn independently)."""

    fill: tuple[float, float] = (0.35, 0.85)  # container height / patch height after zoom
    max_zoom: float = 5.0
    p_see_through: float = 0.7  # a clear container shows the new (light) field through
    see_through: tuple[float, float] = (0.4, 0.85)
    p_white_container: float = 0.25  # white cup on white
    p_shadow: float = 0.6
    p_coin: float = 0.6  # a coin-like disc beside the container (labelled background)
    noise_sigma: tuple[float, float] = (0.5, 6.0)
    p_blur: float = 0.4
    p_jpeg: float = 0.5


def studio_background(rng: np.random.Generator, h: int, w: int) -> NDArray[np.float32]:
    """A plain light studio field (h, w, 3) float in [0, 1]: a random near-white or light
    grey colour, slightly tinted, with a soft vertical gradient (sweep lighting) and a faint
    horizontal fall-off. Pure (given the generator)."""
    level = rng.uniform(0.72, 1.0)
    colour = np.clip(level + rng.normal(0, 0.025, 3), 0, 1).astype(np.float32)
    yy = np.linspace(0, 1, h, dtype=np.float32)[:, None]
    xx = np.linspace(-1, 1, w, dtype=np.float32)[None, :]
    grad = 1 + rng.uniform(-0.12, 0.08) * (yy - 0.5) * 2
    fall = 1 - rng.uniform(0, 0.08) * xx ** 2
    shade = (grad * fall)[..., None]
    return np.asarray(np.clip(colour[None, None, :] * shade, 0, 1), np.float32)


def draw_coin(img: NDArray[np.float32], keep: NDArray[np.bool_], rng: np.random.Generator,
              radius_px: float) -> NDArray[np.bool_]:
    """Draw a coin-like shaded disc of ``radius_px`` (brass, silver or bimetallic: a brass
    ring round a silver centre) into ``img`` (in place) at a random place clear of the
    ``keep`` pixels; returns the coin's pixels (empty when none fits in 20 tries)."""
    h, w = keep.shape
    r = max(2, int(round(radius_px)))
    clear = cv2.dilate(keep.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    brass = np.array([0.25, 0.6, 0.75], np.float32) + rng.normal(0, 0.04, 3)  # BGR
    silver = np.full(3, rng.uniform(0.55, 0.8), np.float32) + rng.normal(0, 0.02, 3)
    kind = int(rng.integers(3))
    for _ in range(20):
        cx, cy = int(rng.integers(w)), int(rng.integers(h))
        disc = np.zeros((h, w), np.uint8)
        cv2.circle(disc, (cx, cy), r, 1, -1)
        sel = disc > 0
        if not sel.any() or (sel & clear).any():
            continue
        inner = np.zeros((h, w), np.uint8)
        cv2.circle(inner, (cx, cy), max(1, int(r * rng.uniform(0.6, 0.75))), 1, -1)
        colour = np.where((inner > 0)[..., None], silver if kind != 1 else brass,
                          brass if kind != 2 else silver)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        light = 1 + 0.25 * ((cy - yy) + (cx - xx)) / (2 * r)  # lit from the upper left
        relief = 0.85 + 0.15 * value_noise(rng, h, w, max(1.5, r / 3))
        coin = np.clip(colour * (light * relief)[..., None], 0, 1)
        img[sel] = coin[sel]
        return np.asarray(sel, np.bool_)
    return np.zeros((h, w), np.bool_)


def _central_crop(img_bgr: UInt8Image, labels: NDArray[np.uint8], size: tuple[int, int]
                  ) -> tuple[UInt8Image, NDArray[np.uint8]]:
    """The central (h, w) = ``size`` crop of a frame and its labels, unscaled (copies; the
    frame's own size where it is smaller): the zooms' answer for a frame without a
    container."""
    h, w = size
    y0, x0 = max(0, (labels.shape[0] - h) // 2), max(0, (labels.shape[1] - w) // 2)
    return img_bgr[y0:y0 + h, x0:x0 + w].copy(), labels[y0:y0 + h, x0:x0 + w].copy()


def zoom_on_container(img_bgr: UInt8Image, labels: NDArray[np.uint8], size: tuple[int, int],
                      rng: np.random.Generator, fill: tuple[float, float], max_zoom: float
                      ) -> tuple[UInt8Image, NDArray[np.uint8]]:
    """A (h, w) = ``size`` crop of a whole frame, scaled about the container so that its
    height is a random ``fill`` fraction of the crop's (zoom ≥ 1, ≤ ``max_zoom``),
    centred on it with some jitter; outside the frame: black, labelled background."""
    h, w = size
    ys, xs = np.nonzero(labels == 1)
    if xs.size == 0:
        return _central_crop(img_bgr, labels, size)
    bh = float(ys.max() - ys.min() + 1)
    z = float(np.clip(rng.uniform(*fill) * h / bh, 1.0, max_zoom))
    cy = 0.5 * (ys.min() + ys.max()) + rng.uniform(-0.15, 0.15) * h / z
    cx = 0.5 * (xs.min() + xs.max()) + rng.uniform(-0.25, 0.25) * w / z
    m = np.array([[z, 0, w / 2 - z * cx], [0, z, h / 2 - z * cy]], np.float32)
    out = cv2.warpAffine(img_bgr, m, (w, h), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))
    lab = cv2.warpAffine(labels, m, (w, h), flags=cv2.INTER_NEAREST,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return np.asarray(out, np.uint8), np.asarray(lab, np.uint8)


def studio_patch(img_bgr: UInt8Image, labels: NDArray[np.uint8], rng: np.random.Generator,
                 cfg: StudioConfig = StudioConfig()) -> tuple[UInt8Image, NDArray[np.uint8]]:
    """A product-photo-like copy of a patch: the background (every pixel that is neither
    container nor jug, the person's too) replaced by :func:`studio_background` with an
    optional contact shadow and coin disc (both background, label 0); a clear container
    sometimes shows the light field through its body, an opaque one is sometimes white;
    then mild noise, blur and JPEG. Labels: 0/1/2 (:data:`PERSON` becomes 0). Zoom is
    :func:`zoom_on_container`'s job (before this)."""
    h, w = labels.shape
    img = np.asarray(img_bgr, np.float32) / 255.0
    lab = np.where(labels == PERSON, 0, labels).astype(np.uint8)
    cont, keep = lab == 1, lab > 0
    bg = studio_background(rng, h, w)
    if rng.random() < cfg.p_shadow:
        bg = contact_shadow(bg, keep, rng)
    if cont.any() and rng.random() < cfg.p_white_container:
        _recolour(img, cont, np.clip(rng.uniform(0.85, 1.0) + rng.normal(0, 0.02, 3), 0, 1)
                  .astype(np.float32))
    img = np.where(keep[..., None], img, bg)
    if cont.any() and rng.random() < cfg.p_see_through:
        a = np.float32(rng.uniform(*cfg.see_through))
        body = cv2.erode(cont.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        img[body] = a * bg[body] + (1 - a) * img[body]
    if cont.any() and rng.random() < cfg.p_coin:
        ys = np.nonzero(cont)[0]
        draw_coin(img, keep, rng, (ys.max() - ys.min() + 1) * rng.uniform(0.12, 0.3))
    img = np.clip(img * rng.uniform(0.9, 1.08), 0, 1)
    if rng.random() < cfg.p_blur:
        img = cast(NDArray[np.floating[Any]],  # cv2's stub: MatLike; the dtype is kept
                   cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.3, 1.0))))
    out = np.clip(img * 255 + rng.normal(0, rng.uniform(*cfg.noise_sigma), img.shape), 0, 255)
    u8 = out.astype(np.uint8)
    if rng.random() < cfg.p_jpeg:
        u8 = _jpeg(u8, int(rng.integers(50, 95)))
    return np.ascontiguousarray(u8), lab


# ----------------------------------------------------------------------------- scale jitter
def _area_labels(labels: NDArray[np.uint8], z: float) -> NDArray[np.uint8]:
    """Labels (H, W) shrunk by ``z`` < 1 as :func:`pipeline.training.train_segmentation.
    downscale_labels` does it (a pixel is container or jug when a quarter of its area is,
    container winning ties; :data:`PERSON` when half is), for any real factor."""
    hh, ww = labels.shape
    size = (max(1, int(round(ww * z))), max(1, int(round(hh * z))))

    def share(k: int) -> NDArray[np.float32]:
        return np.asarray(cv2.resize((labels == k).astype(np.float32), size,
                                     interpolation=cv2.INTER_AREA), np.float32)

    out = np.zeros((size[1], size[0]), np.uint8)
    out[share(PERSON) >= 0.5] = PERSON
    out[share(2) >= 0.25] = 2
    out[share(1) >= 0.25] = 1
    return out


def scale_on_container(img_bgr: UInt8Image, labels: NDArray[np.uint8], size: tuple[int, int],
                       rng: np.random.Generator, fill: tuple[float, float],
                       zoom: tuple[float, float] = (0.5, 5.0)
                       ) -> tuple[UInt8Image, NDArray[np.uint8]]:
    """A (h, w) = ``size`` patch of a whole frame scaled about its container, in or out, so
    that the container's height is a log-uniform random fraction in ``fill`` of the patch's
    height (the factor clipped to ``zoom``); the container's centre aimed within ±25 % of the
    patch's size of its centre, the patch then moved to lie inside the scaled frame where
    the frame is large enough. The background stays the frame's own room, never a plain
    field; where the patch must leave the frame (a shrunk frame smaller than the patch) it
    is mirrored (``BORDER_REFLECT_101``, the labels with it). Zooming out averages areas
    (``INTER_AREA``, labels as :func:`_area_labels`) and shifts by whole pixels; zooming in
    is bilinear (labels nearest). Labels keep 0/1/2 and :data:`PERSON`. A frame without a
    container gives its central crop, unscaled. Pure given the generator (3 draws when
    there is a container)."""
    h, w = size
    fh, fw = labels.shape
    ys, xs = np.nonzero(labels == 1)
    if xs.size == 0:
        return _central_crop(img_bgr, labels, size)
    bh = float(ys.max() - ys.min() + 1)
    target = float(np.exp(rng.uniform(np.log(fill[0]), np.log(fill[1])))) * h
    z = float(np.clip(target / bh, zoom[0], zoom[1]))
    px = w / 2 + rng.uniform(-0.25, 0.25) * w  # where the container's centre is aimed
    py = h / 2 + rng.uniform(-0.25, 0.25) * h
    cx, cy = 0.5 * (xs.min() + xs.max()), 0.5 * (ys.min() + ys.max())
    if z >= 1:
        src, lab, k, sw, sh = img_bgr, labels, z, fw * z, fh * z
    else:  # shrink first (area average), then shift by whole pixels
        wh = (max(1, int(round(fw * z))), max(1, int(round(fh * z))))
        src = np.asarray(cv2.resize(img_bgr, wh, interpolation=cv2.INTER_AREA), np.uint8)
        lab = _area_labels(labels, z)
        cx, cy = cx * wh[0] / fw, cy * wh[1] / fh
        k, sw, sh = 1.0, float(wh[0]), float(wh[1])
    # the patch's top-left corner in the scaled frame, inside it when it fits
    ox = float(np.clip(k * cx - px, 0, sw - w)) if sw >= w else k * cx - px
    oy = float(np.clip(k * cy - py, 0, sh - h)) if sh >= h else k * cy - py
    if k == 1.0:
        ox, oy = float(round(ox)), float(round(oy))
    m = np.array([[k, 0, -ox], [0, k, -oy]], np.float32)
    flags = cv2.INTER_LINEAR if k > 1 else cv2.INTER_NEAREST
    out = cv2.warpAffine(src, m, (w, h), flags=flags, borderMode=cv2.BORDER_REFLECT_101)
    lab_out = cv2.warpAffine(lab, m, (w, h), flags=cv2.INTER_NEAREST,
                             borderMode=cv2.BORDER_REFLECT_101)
    return np.asarray(out, np.uint8), np.asarray(lab_out, np.uint8)


# ----------------------------------------------------------------------------- one patch
@dataclass(frozen=True)
class PatchRecipe:
    """How :func:`training_patch` makes one training patch: fractions of patches
    domain-randomised (``augment``), product-photo-like (``studio``, zoomed on the
    container unless ``studio_zoom`` is False) and scaled about the container on their own
    room background (``zoom``, the container's height a ``zoom_fill`` fraction of the
    patch's, the factor within ``zoom_range``), and given one more container, a procedural
    solid of revolution (``solids``, :func:`pipeline.training.solids.paste_solid`, not on
    studio patches). The fractions 0 draw nothing from the generator, so a recipe without
    studio, zoom or solid patches gives the stream of the weights trained before these
    existed."""

    augment: float = 0.8
    studio: float = 0.0
    studio_zoom: bool = True
    studio_cfg: StudioConfig = StudioConfig()
    zoom: float = 0.0
    zoom_fill: tuple[float, float] = (0.10, 0.85)
    zoom_range: tuple[float, float] = (0.5, 5.0)
    solids: float = 0.0
    solid_cfg: SolidConfig | None = None  # None: SolidConfig's defaults


def with_solid(img_bgr: UInt8Image, labels: NDArray[np.uint8], rng: np.random.Generator,
               recipe: PatchRecipe) -> tuple[UInt8Image, NDArray[np.uint8]]:
    """The patch with a procedural solid drawn in for a fraction ``recipe.solids`` of
    calls (:func:`pipeline.training.solids.paste_solid`; copies), else the patch itself;
    draws nothing from the generator when the fraction is 0."""
    if not (recipe.solids and rng.random() < recipe.solids):
        return img_bgr, labels
    cfg = recipe.solid_cfg or SolidConfig()
    img = np.asarray(img_bgr, np.float32) / 255.0
    lab = np.array(labels, np.uint8)
    paste_solid(img, lab, rng, cfg)
    if cfg.p_negative and rng.random() < cfg.p_negative:
        paste_negative(img, lab, rng)
    if cfg.p_jug and rng.random() < cfg.p_jug:
        paste_jug(img, lab, rng, cfg)
    return np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8), lab


NO_ZOOM = AugmentConfig(p_zoom=0.0)
""":func:`augment` without its own random zoom (for patches already scaled)."""


def training_patch(frame_bgr: UInt8Image, labels: NDArray[np.uint8],
                   container_px: NDArray[np.intp], size: tuple[int, int],
                   rng: np.random.Generator, recipe: PatchRecipe
                   ) -> tuple[UInt8Image, NDArray[np.uint8]]:
    """One (h, w) = ``size`` training patch and its labels (0/1/2) from a whole frame and
    its labels (0/1/2/:data:`PERSON`); ``container_px`` are the frame's container pixels
    (row, col). In order: a studio patch (``recipe.studio``, frames with ≥ 60 container
    px); else a patch scaled about the container (``recipe.zoom``,
    :func:`scale_on_container`, then :func:`augment` without its zoom for a fraction
    ``recipe.augment``); else the usual crop — 70 % near a random container pixel, else
    anywhere — domain-randomised for a fraction ``recipe.augment``. Pure given the
    generator."""
    ph, pw = size
    fh, fw = labels.shape
    studio = bool(recipe.studio and len(container_px) >= 60 and rng.random() < recipe.studio)
    cfg = recipe.studio_cfg
    if studio and recipe.studio_zoom:
        return studio_patch(*zoom_on_container(frame_bgr, labels, size, rng, cfg.fill,
                                               cfg.max_zoom), rng, cfg)
    if not studio and recipe.zoom and len(container_px) and rng.random() < recipe.zoom:
        xi, yi = with_solid(*scale_on_container(frame_bgr, labels, size, rng,
                                                recipe.zoom_fill, recipe.zoom_range),
                            rng, recipe)
        if rng.random() < recipe.augment:
            xi, yi = augment(xi, yi, rng, NO_ZOOM)
        return xi, np.where(yi == PERSON, 0, yi).astype(np.uint8)
    if len(container_px) and rng.random() < 0.7:
        cy, cx = container_px[rng.integers(len(container_px))]
        y0 = int(np.clip(cy - ph // 2 + rng.integers(-ph // 4, ph // 4 + 1), 0, fh - ph))
        x0 = int(np.clip(cx - pw // 2 + rng.integers(-pw // 4, pw // 4 + 1), 0, fw - pw))
    else:
        y0 = int(rng.integers(fh - ph + 1))
        x0 = int(rng.integers(fw - pw + 1))
    xi, yi = frame_bgr[y0:y0 + ph, x0:x0 + pw], labels[y0:y0 + ph, x0:x0 + pw]
    if studio:  # studio without zoom: the plain background on the usual crop
        xi, yi = studio_patch(xi, yi, rng, cfg)
    else:
        xi, yi = with_solid(xi, yi, rng, recipe)
        if rng.random() < recipe.augment:
            xi, yi = augment(xi, yi, rng)
    return xi, np.where(yi == PERSON, 0, yi).astype(np.uint8)
