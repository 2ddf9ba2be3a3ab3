"""Procedural solids of revolution drawn into training patches as extra containers.

The renders only ever show CCM's nine container shapes, so the segmenter learns those
shapes; real tables hold bottles with necks and caps, tumblers, stemmed glasses, mugs of
any proportion. :func:`paste_solid` draws one random solid of revolution
(:func:`random_profile`: cup, barrel tumbler, bottle, stemmed glass) into a patch, seen
from a random elevation (the rim and base as ellipses), opaque (shaded body, sometimes a
printed band) or clear (the patch's own background seen through it, refracted, tinted,
with bright and dark edges, sometimes a liquid inside), and labels it container. What
lies behind it loses its label; fingers drawn across it are background (a hand in front
is not the container), a contact shadow under it is background too. It may be tilted
(``tilt_deg``). So that the paste's own look does not become the container's cue, the
same drawing makes objects of other shapes that are background (:func:`paste_negative`:
boxes, heads, arms, blobs) and CCM-like jugs at any tilt that are jug
(:func:`paste_jug`).

Pure given the generator (``numpy.random.Generator``); shapes are in patch pixels.

>>> rng = np.random.default_rng(0)
>>> img = np.full((96, 128, 3), 0.5, np.float32); lab = np.zeros((96, 128), np.uint8)
>>> paste_solid(img, lab, rng)
>>> int(lab.max()), bool((lab == 1).sum() > 50)
(1, True)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from pipeline.training.textures import contact_shadow, procedural_texture

KINDS: tuple[str, ...] = ("cup", "tumbler", "bottle", "stemmed")


@dataclass(frozen=True)
class SolidConfig:
    """Ranges and probabilities of :func:`paste_solid` (each drawn independently)."""

    fill: tuple[float, float] = (0.2, 0.9)  # solid height / patch height (log-uniform)
    aspect: tuple[float, float] = (0.7, 4.0)  # height / widest diameter (log-uniform)
    sin_elevation: tuple[float, float] = (0.0, 0.55)  # the camera above the rim
    p_clear: float = 0.5
    p_band: float = 0.5  # an opaque solid's printed band (label, sleeve)
    p_liquid: float = 0.4  # a clear solid holds a coloured or clear liquid
    p_shadow: float = 0.5
    p_fingers: float = 0.3
    p_negative: float = 0.0  # of a call: a shaded object of another shape, background
    p_jug: float = 0.0  # of a call: a CCM-like jug drawn the same way, labelled jug
    tilt_deg: float = 0.0  # standard deviation of a solid's tilt in the image
    p_clear_band: float = 0.0  # a clear solid's printed band (a bottle's label); 0: not drawn
    p_dark_tint: float = 0.0  # a tinted clear solid as dark as a wine bottle; 0: not drawn


NEGATIVE_KINDS: tuple[str, ...] = ("box", "head", "arm", "blob")


def random_profile(rng: np.random.Generator, n: int = 40
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], str]:
    """A random outer profile: heights ``z`` (n,) from 0 (base) to 1 (top) and radii
    ``r`` (n,) with the widest 1, both as fractions, and its kind (:data:`KINDS`)."""
    kind = KINDS[int(rng.integers(len(KINDS)))]
    z = np.linspace(0.0, 1.0, n)
    if kind == "cup":  # straight taper, wider at the top or not
        r = rng.uniform(0.55, 1.0) + (1 - rng.uniform(0.55, 1.0)) * z
    elif kind == "tumbler":  # a barrel or a waisted glass
        r = 1 - rng.uniform(-0.15, 0.25) * (2 * z - 1) ** 2 - rng.uniform(0, 0.15) * z
    elif kind == "bottle":
        shoulder = rng.uniform(0.45, 0.75)
        neck_lo = shoulder + rng.uniform(0.08, 0.2)
        neck_r, cap_z = rng.uniform(0.18, 0.45), rng.uniform(0.88, 0.96)
        t = np.clip((z - shoulder) / max(neck_lo - shoulder, 1e-6), 0, 1)
        r = np.where(z < shoulder, 1.0, 1 - (1 - neck_r) * (3 * t**2 - 2 * t**3))
        r = np.where(z > cap_z, neck_r * rng.uniform(1.0, 1.2), r)
    else:  # stemmed: foot, stem, bowl
        stem_top = rng.uniform(0.2, 0.5)
        foot_r, stem_r = rng.uniform(0.55, 0.9), rng.uniform(0.05, 0.12)
        u = np.clip((z - stem_top) / (1 - stem_top), 0, 1)
        bowl = stem_r + (1 - stem_r) * u ** rng.uniform(0.35, 1.0)
        r = np.where(z < 0.03, foot_r, np.where(z < stem_top, stem_r, bowl))
    r = np.clip(r, 0.03, None)
    return z, r / r.max(), kind


def solid_mask(z: NDArray[np.float64], r: NDArray[np.float64], shape: tuple[int, int],
               base_px: tuple[float, float], height_px: float, width_px: float,
               sin_el: float) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """The silhouette (h, w) of the profile (``z``, ``r`` as :func:`random_profile`)
    standing at ``base_px`` (x, y of the base's centre), ``height_px`` tall and
    ``width_px`` across at its widest, seen from an elevation of sin ``sin_el`` (an
    orthographic view: each circle of the profile an ellipse), and the top opening's
    ellipse (the inside seen over the rim)."""
    h, w = shape
    m = np.zeros((h, w), np.uint8)
    cos_el = float(np.sqrt(1 - sin_el**2))
    bx, by = base_px
    ys = by - z * height_px * cos_el
    a = r * width_px / 2
    prev = None
    for y, ax in zip(ys, a, strict=True):
        b = max(ax * sin_el, 0.5)
        cv2.ellipse(m, (int(round(bx)), int(round(y))), (int(round(max(ax, 1))), int(round(b))),
                    0, 0, 360, 1, -1)
        if prev is not None:
            py, pa = prev
            quad = np.array([[bx - pa, py], [bx + pa, py], [bx + ax, y], [bx - ax, y]])
            cv2.fillConvexPoly(m, np.round(quad).astype(np.int32), 1)
        prev = (y, ax)
    top = np.zeros((h, w), np.uint8)
    at = a[-1] * 0.92
    if sin_el > 0.05:
        cv2.ellipse(top, (int(round(bx)), int(round(ys[-1]))),
                    (int(round(max(at, 1))), int(round(max(at * sin_el, 0.5)))), 0, 0, 360, 1, -1)
    return m > 0, top > 0


def _across(mask: NDArray[np.bool_]) -> NDArray[np.float32]:
    """Per pixel of ``mask``, its place across its row's span, −1 (left) to 1 (right)."""
    h, w = mask.shape
    xx = np.broadcast_to(np.arange(w, dtype=np.float32), (h, w))
    lo = np.where(mask, xx, np.inf).min(axis=1, keepdims=True)
    hi = np.where(mask, xx, -np.inf).max(axis=1, keepdims=True)
    span = np.maximum(hi - lo, 1.0)
    u = np.where(mask, 2 * (xx - lo) / span - 1, 0.0)
    return np.asarray(np.clip(u, -1, 1), np.float32)


def paste_solid(img: NDArray[np.float32], lab: NDArray[np.uint8], rng: np.random.Generator,
                cfg: SolidConfig = SolidConfig()) -> None:
    """Draw one random solid (see the module docstring), tilted by a random angle (normal,
    ``cfg.tilt_deg`` standard deviation), into ``img`` (h, w, 3) float BGR in [0, 1] and
    label it 1 in ``lab`` (h, w), both in place."""
    angle = float(rng.normal(0, cfg.tilt_deg)) if cfg.tilt_deg else 0.0
    _rotated(img, lab, angle, lambda i, y: _draw_solid(i, y, rng, cfg))


def paste_jug(img: NDArray[np.float32], lab: NDArray[np.uint8], rng: np.random.Generator,
              cfg: SolidConfig = SolidConfig()) -> None:
    """Draw a jug like CCM's (a white or light grey cylinder, dark tape strips, a handle on
    one side) at any tilt (pouring) into ``img`` and label it 2 (jug) in ``lab``, in place
    and drawn as :func:`paste_solid` draws its solids: so the paste's look says nothing of
    container against jug."""
    angle = float(rng.uniform(-110, 110))
    _rotated(img, lab, angle, lambda i, y: _draw_jug(i, y, rng, cfg))


def _rotated(img: NDArray[np.float32], lab: NDArray[np.uint8], angle_deg: float,
             draw: Callable[[NDArray[np.float32], NDArray[np.uint8]], None]) -> None:
    """Run ``draw`` on the patch turned by −``angle_deg`` about its centre and put what it
    changed back turned by +``angle_deg`` (in place): an upright drawing comes out tilted."""
    if abs(angle_deg) < 0.5:
        draw(img, lab)
        return
    h, w = lab.shape
    m = cv2.getRotationMatrix2D((w / 2, h / 2), angle_deg, 1.0)
    inv = cv2.WARP_INVERSE_MAP | cv2.INTER_LINEAR
    img_r = np.asarray(cv2.warpAffine(img, m, (w, h), flags=inv,
                                      borderMode=cv2.BORDER_REFLECT), np.float32)
    lab_r = np.asarray(cv2.warpAffine(lab, m, (w, h), flags=cv2.WARP_INVERSE_MAP |
                                      cv2.INTER_NEAREST, borderMode=cv2.BORDER_REFLECT),
                       np.uint8)
    before, lab_before = img_r.copy(), lab_r.copy()
    draw(img_r, lab_r)
    touched = (np.abs(img_r - before).max(axis=2) > 1e-6) | (lab_r != lab_before)
    back = cv2.warpAffine(touched.astype(np.uint8), m, (w, h), flags=cv2.INTER_NEAREST) > 0
    img[back] = np.asarray(cv2.warpAffine(img_r, m, (w, h), flags=cv2.INTER_LINEAR),
                           np.float32)[back]
    lab[back] = np.asarray(cv2.warpAffine(lab_r, m, (w, h), flags=cv2.INTER_NEAREST),
                           np.uint8)[back]


def _placed(rng: np.random.Generator, shape: tuple[int, int], fill: tuple[float, float],
            aspect: tuple[float, float], sin_elevation: tuple[float, float]
            ) -> tuple[float, float, float, float, float]:
    """A solid's height and width (px), the sine of the view's elevation, and its base's
    centre (x, y) in a patch (drawn in that order)."""
    h, w = shape
    hp = float(np.exp(rng.uniform(*np.log(fill)))) * h
    wp = min(hp / float(np.exp(rng.uniform(*np.log(aspect)))), 0.9 * w)
    sin_el = float(rng.uniform(*sin_elevation))
    bx = float(rng.uniform(0.15, 0.85) * w)
    return hp, wp, sin_el, bx, float(rng.uniform(min(0.55, hp / h), 1.05) * h)


def _body_colour(rng: np.random.Generator) -> NDArray[np.float32]:
    """An opaque container's colour, BGR in [0, 1]: anything but the jug's white or light
    grey (a white cup is in the renders already)."""
    c = rng.uniform(0.05, 0.95, 3).astype(np.float32)
    if c.min() > 0.65 and c.max() - c.min() < 0.2:
        c = c * np.float32(0.7)
    return c


def _draw_solid(img: NDArray[np.float32], lab: NDArray[np.uint8], rng: np.random.Generator,
                cfg: SolidConfig) -> None:
    """:func:`paste_solid` upright."""
    h, w = lab.shape
    z, r, kind = random_profile(rng)
    hp, wp, sin_el, bx, by = _placed(rng, (h, w), cfg.fill, cfg.aspect, cfg.sin_elevation)
    body, top = solid_mask(z, r, (h, w), (bx, by), hp, wp, sin_el)
    if body.sum() < 12:
        return
    if rng.random() < cfg.p_shadow:
        img[:] = contact_shadow(img, body, rng)
    u = _across(body)
    light = float(rng.uniform(-0.6, 0.6))  # where the highlight falls across the body
    yy = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    if rng.random() < cfg.p_clear:
        # the background seen through, squeezed towards the axis (refraction), tinted
        squeeze = rng.uniform(0.5, 0.95)
        xs = (bx + (np.arange(w, dtype=np.float32) - bx) * squeeze).astype(np.float32)
        behind = cv2.remap(img, np.broadcast_to(xs, (h, w)).astype(np.float32),
                           yy.astype(np.float32), cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REFLECT)
        tint = np.ones(3, np.float32)
        if rng.random() < 0.3:  # green or brown glass
            tint = np.array([0.55, 0.8, 0.55] if rng.random() < 0.5 else [0.3, 0.5, 0.75],
                            np.float32) * rng.uniform(0.7, 1.0)
            # the new options draw from the generator only when asked: the recipes before
            # them give the same patches
            if cfg.p_dark_tint > 0 and rng.random() < cfg.p_dark_tint:
                tint = tint * np.float32(rng.uniform(0.25, 0.6))
        see = behind * tint * rng.uniform(0.75, 1.0) + rng.uniform(0, 0.08)
        if rng.random() < cfg.p_liquid:
            level = by - rng.uniform(0.2, 0.85) * hp * np.sqrt(1 - sin_el**2)
            colour = rng.uniform(0.1, 0.9, 3).astype(np.float32)
            alpha = np.float32(rng.uniform(0.25, 0.8))
            wet = body & (yy > level)
            see[wet] = alpha * colour + (1 - alpha) * see[wet]
        edge_w = rng.uniform(0.08, 0.25)
        edge = np.clip((np.abs(u) - (1 - edge_w)) / edge_w, 0, 1)[..., None]
        rim_c = np.float32(rng.uniform(0.05, 0.35) if rng.random() < 0.6 else rng.uniform(0.7, 1))
        out = see * (1 - 0.7 * edge) + 0.7 * edge * rim_c
        out = out + _streak(u, light, rng, (0.2, 0.6), (0.04, 0.12))
        if cfg.p_clear_band > 0 and rng.random() < cfg.p_clear_band:
            out = np.where(_band(body, yy, by, hp, sin_el, rng)[..., None],
                           procedural_texture(rng, h, w) * _shade(u, light)[..., None], out)
        img[body] = np.clip(out, 0, 1)[body]
        if top.any():
            img[top] = np.clip(img[top] * 0.9 + 0.05, 0, 1)
    else:
        colour = _body_colour(rng)
        shade = _shade(u, light)
        out = np.asarray(colour[None, None, :] * shade[..., None], np.float64)
        if rng.random() < cfg.p_band:
            band = _band(body, yy, by, hp, sin_el, rng)
            tex = procedural_texture(rng, h, w) * shade[..., None]
            out = np.where(band[..., None], tex, out)
        out = out + _streak(u, light, rng, (0.0, 0.5))
        img[body] = np.clip(out, 0, 1)[body]
        if top.any() and kind != "bottle":  # the inside over the rim, in shadow
            img[top] = np.clip(colour * rng.uniform(0.3, 0.7), 0, 1)
    lab[body] = 1
    if rng.random() < cfg.p_fingers:
        _fingers(img, lab, body, rng)


def _band(body: NDArray[np.bool_], yy: NDArray[np.float32], base_y: float, height_px: float,
          sin_el: float, rng: np.random.Generator) -> NDArray[np.bool_]:
    """A printed band round a solid (a label, a sleeve): the rows of ``body`` between two
    random heights (10–80 % of its ``height_px`` above the base at row ``base_y``, at least
    8 % apart), foreshortened by the elevation."""
    cos_el = np.sqrt(1 - sin_el**2)
    z0, z1 = sorted(rng.uniform(0.1, 0.8, 2))
    lo_y, hi_y = base_y - z0 * height_px * cos_el, base_y - max(z1, z0 + 0.08) * height_px * cos_el
    return np.asarray(body & (yy < lo_y) & (yy > hi_y), bool)


def _shade(u: NDArray[np.float32], light: float) -> NDArray[np.float32]:
    """Diffuse shading (0.5–1) of a cylinder across its width ``u`` (−1…1), lit from
    ``light``."""
    return np.asarray(0.5 + 0.5 * np.sqrt(np.clip(1 - (u - 0.5 * light) ** 2, 0, 1)),
                      np.float32)


def _streak(u: NDArray[np.float32], light: float, rng: np.random.Generator,
            strength: tuple[float, float], width: tuple[float, float] = (0.05, 0.15)
            ) -> NDArray[np.float32]:
    """A vertical specular streak (h, w, 1) at ``light`` across ``u``, of a random
    ``width`` (in units of ``u``) and ``strength`` (added brightness), drawn in that
    order."""
    wd = rng.uniform(*width)
    return np.asarray(np.exp(-((u - light) / wd) ** 2)[..., None] * rng.uniform(*strength),
                      np.float32)


def _draw_jug(img: NDArray[np.float32], lab: NDArray[np.uint8], rng: np.random.Generator,
              cfg: SolidConfig) -> None:
    """:func:`paste_jug` upright."""
    h, w = lab.shape
    z = np.linspace(0.0, 1.0, 12)
    r = 1 - rng.uniform(0, 0.1) * z
    hp, wp, sin_el, bx, by = _placed(rng, (h, w), (cfg.fill[0], 0.7), (1.1, 2.2),
                                     cfg.sin_elevation)
    body, _ = solid_mask(z, r, (h, w), (bx, by), hp, wp, sin_el)
    if body.sum() < 12:
        return
    side = 1 if rng.random() < 0.5 else -1
    handle = np.zeros((h, w), np.uint8)  # half an ellipse's outline on that side
    cv2.ellipse(handle, (int(bx + side * wp / 2), int(by - 0.55 * hp)),
                (max(1, int(wp * 0.22)), max(1, int(hp * 0.28))), 0,
                -90 if side > 0 else 90, 90 if side > 0 else 270, 1, max(1, int(wp * 0.08)))
    jug = body | ((handle > 0) & ~body)
    u = _across(body)
    light = float(rng.uniform(-0.6, 0.6))
    white = np.clip(rng.uniform(0.75, 1.0) + rng.normal(0, 0.03, 3), 0, 1).astype(np.float32)
    out = white[None, None, :] * _shade(u, light)[..., None] + _streak(u, light, rng,
                                                                     (0.0, 0.2))
    yy = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    for _ in range(int(rng.integers(1, 4))):  # dark tape, across or along
        if rng.random() < 0.5:
            y0 = by - rng.uniform(0.05, 0.9) * hp
            tape = (yy > y0) & (yy < y0 + rng.uniform(0.05, 0.15) * hp)
        else:
            u0 = rng.uniform(-0.8, 0.6)
            tape = (u > u0) & (u < u0 + rng.uniform(0.1, 0.4))
        out = np.where((tape & body)[..., None], np.float32(rng.uniform(0.02, 0.15)), out)
    out = np.where(((handle > 0) & ~body)[..., None], white * 0.8, out)
    img[jug] = np.clip(out, 0, 1)[jug]
    lab[jug] = 2
    if rng.random() < cfg.p_fingers:
        _fingers(img, lab, jug, rng)


def _skin(rng: np.random.Generator) -> NDArray[np.float32]:
    """A random skin colour, BGR in [0, 1]."""
    c = np.array([0.55, 0.65, 0.85], np.float32) * rng.uniform(0.4, 1.1) + rng.normal(0, 0.04, 3)
    return np.asarray(np.clip(c, 0, 1), np.float32)


def negative_mask(kind: str, shape: tuple[int, int], rng: np.random.Generator
                  ) -> NDArray[np.bool_]:
    """The mask (h, w) of a non-container object of ``kind`` (:data:`NEGATIVE_KINDS`):
    a tilted box, a head-like ellipse, an arm-like thick stroke or an irregular blob,
    10–70 % of the patch's height."""
    h, w = shape
    m = np.zeros((h, w), np.uint8)
    size = float(np.exp(rng.uniform(np.log(0.1), np.log(0.7)))) * h
    cx, cy = rng.uniform(0.1, 0.9) * w, rng.uniform(0.1, 0.9) * h
    if kind == "box":
        rect = ((cx, cy), (size * rng.uniform(0.5, 2.0), size), float(rng.uniform(-25, 25)))
        cv2.fillConvexPoly(m, np.round(cv2.boxPoints(rect)).astype(np.int32), 1)
    elif kind == "head":
        cv2.ellipse(m, (int(cx), int(cy)), (int(size * rng.uniform(0.3, 0.45)), int(size / 2)),
                    float(rng.uniform(-20, 20)), 0, 360, 1, -1)
    elif kind == "arm":
        tilt = float(rng.uniform(0, np.pi))
        dx, dy = np.cos(tilt) * size, np.sin(tilt) * size
        cv2.line(m, (int(cx - dx), int(cy - dy)), (int(cx + dx), int(cy + dy)), 1,
                 max(2, int(size * rng.uniform(0.15, 0.35))))
    else:
        ang = np.sort(rng.uniform(0, 2 * np.pi, 7))
        rad = size / 2 * rng.uniform(0.5, 1.0, 7)
        pts = np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], 1)
        cv2.fillPoly(m, [np.round(pts).astype(np.int32)], 1)
    return m > 0


def paste_negative(img: NDArray[np.float32], lab: NDArray[np.uint8],
                   rng: np.random.Generator) -> None:
    """Draw one shaded object that is not a container (:func:`negative_mask`: a box, a
    head, an arm, a blob; skin-coloured, plain or printed) into ``img`` (h, w, 3) float BGR
    in [0, 1], shaded and highlighted as :func:`paste_solid` shades its solids, and label
    it background in ``lab`` (in front of what it covers), both in place: what a pasted
    solid looks like is not what makes it a container."""
    h, w = lab.shape
    kind = NEGATIVE_KINDS[int(rng.integers(len(NEGATIVE_KINDS)))]
    m = negative_mask(kind, (h, w), rng)
    if m.sum() < 12:
        return
    colour = (_skin(rng) if kind in ("head", "arm") and rng.random() < 0.6
              else rng.uniform(0.05, 0.95, 3).astype(np.float32))
    u = _across(m)
    light = float(rng.uniform(-0.6, 0.6))
    if rng.random() < 0.5:
        shade = _shade(u, light)
    else:  # rounded all round
        d = cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 3)
        shade = 0.5 + 0.5 * np.sqrt(d / max(float(d.max()), 1.0))
    out = colour[None, None, :] * shade[..., None]
    if rng.random() < 0.4:  # printed (a box's artwork, a patterned sleeve)
        out = procedural_texture(rng, h, w) * shade[..., None]
    out = out + _streak(u, light, rng, (0.0, 0.4))
    img[m] = np.clip(out, 0, 1)[m]
    lab[m] = 0


def _fingers(img: NDArray[np.float32], lab: NDArray[np.uint8], body: NDArray[np.bool_],
             rng: np.random.Generator) -> None:
    """Two to four skin-coloured fingers across ``body``, labelled background."""
    ys, xs = np.nonzero(body)
    y = float(rng.uniform(ys.min() + 0.2 * (ys.max() - ys.min()), ys.max()))
    span = float(xs.max() - xs.min() + 1)
    thick = max(2, int(round(span * rng.uniform(0.1, 0.2))))
    skin = _skin(rng)
    m = np.zeros(lab.shape, np.uint8)
    side = 1 if rng.random() < 0.5 else -1
    x_in = float(xs.mean()) + side * span * rng.uniform(-0.1, 0.4)
    x_out = float(xs.mean()) - side * span * rng.uniform(0.6, 0.9)
    for k in range(int(rng.integers(2, 5))):
        yk = y - k * thick * 1.1
        cv2.line(m, (int(x_out), int(yk)), (int(x_in), int(yk + rng.normal(0, 1))), 1, thick)
    sel = m > 0
    img[sel] = skin
    lab[sel] = 0
