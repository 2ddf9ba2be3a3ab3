"""Procedural surfaces for the segmentation training's synthetic patches (never real
images): smooth value noise, walls, wood, fabric, stripes and tablecloths, a whole room
behind a table, and a soft contact shadow under an object. Pure given the generator
(``numpy.random.Generator``); images are float BGR in [0, 1]."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray


def value_noise(rng: np.random.Generator, h: int, w: int, cell: float) -> NDArray[np.float32]:
    """Smooth noise in [0, 1] of size (h, w) with features ~``cell`` px."""
    gh, gw = max(2, int(h / cell) + 2), max(2, int(w / cell) + 2)
    grid = rng.random((gh, gw)).astype(np.float32)
    return np.asarray(cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC).clip(0, 1),
                      np.float32)


def procedural_texture(rng: np.random.Generator, h: int, w: int) -> NDArray[np.float32]:
    """A random real-looking surface (h, w, 3) float in [0, 1]: plain painted wall with a
    lighting gradient, wood grain, fabric, stripes, blotches or a tablecloth of dots."""
    base: NDArray[np.floating[Any]] = rng.uniform(0.05, 0.95, 3).astype(np.float32)
    if rng.random() < 0.4:  # greyish (walls, clothes)
        base = np.full(3, rng.uniform(0.1, 0.95), np.float32) + rng.normal(0, 0.04, 3)
    kind = int(rng.integers(6))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    if kind == 0:  # plain wall + gradient
        shade = 0.85 + 0.15 * value_noise(rng, h, w, max(h, w) / 2)
    elif kind == 1:  # wood grain
        n = value_noise(rng, h, w, 24)
        ang = rng.uniform(0, np.pi)
        t = xx * np.cos(ang) + yy * np.sin(ang)
        shade = 0.8 + 0.12 * np.sin(t / rng.uniform(1.5, 5) + 6 * n) + 0.08 * n
    elif kind == 2:  # fabric / sensor-level texture
        shade = 0.75 + 0.25 * value_noise(rng, h, w, rng.uniform(1.5, 4))
    elif kind == 3:  # stripes
        ang = rng.uniform(0, np.pi)
        t = xx * np.cos(ang) + yy * np.sin(ang)
        shade = 0.7 + 0.3 * (np.sin(t / rng.uniform(2, 12)) > 0)
    elif kind == 4:  # blotches
        shade = 0.6 + 0.4 * (value_noise(rng, h, w, rng.uniform(6, 30)) > 0.5)
    else:  # dotted tablecloth
        period = rng.uniform(5, 14)
        dots = (np.hypot((xx % period) - period / 2, (yy % period) - period / 2)
                < period * rng.uniform(0.15, 0.35))
        shade = np.where(dots, rng.uniform(0.3, 0.8), 1.0)
    tex = base[None, None, :] * np.asarray(shade, np.float32)[..., None]
    if rng.random() < 0.5:  # a second colour
        other = rng.uniform(0.05, 0.95, 3).astype(np.float32)
        m = value_noise(rng, h, w, rng.uniform(8, 40))[..., None] > rng.uniform(0.5, 0.8)
        tex = np.where(m, other[None, None, :] * np.asarray(shade, np.float32)[..., None], tex)
    return np.asarray(np.clip(tex, 0, 1), np.float32)


def room_background(rng: np.random.Generator, h: int, w: int) -> NDArray[np.float32]:
    """A procedural scene (h, w, 3) in [0, 1]: wall above, table below a random horizon,
    sometimes a person-like dark torso and chair arms (procedural, no real imagery)."""
    wall = procedural_texture(rng, h, w)
    out = wall.copy()
    if rng.random() < 0.7:
        horizon = int(rng.uniform(0.45, 0.85) * h)
        table = procedural_texture(rng, h, w)
        out[horizon:] = table[horizon:]
    if rng.random() < 0.5:  # torso / clothes
        cx, cw = rng.uniform(0.2, 0.8) * w, rng.uniform(0.2, 0.45) * w
        top = int(rng.uniform(0.0, 0.4) * h)
        cloth = procedural_texture(rng, h, w) * rng.uniform(0.2, 0.7)
        x0, x1 = int(max(cx - cw / 2, 0)), int(min(cx + cw / 2, w))
        out[top:, x0:x1] = cloth[top:, x0:x1]
    return out


def contact_shadow(bg: NDArray[np.float32], objects: NDArray[np.bool_],
                   rng: np.random.Generator) -> NDArray[np.float32]:
    """``bg`` darkened by a soft elliptical contact shadow under the lowest row of the
    ``objects`` mask (a copy; unchanged when the mask is empty)."""
    ys, xs = np.nonzero(objects)
    if xs.size == 0:
        return bg
    h, w = objects.shape
    cx = float(xs[ys >= ys.max() - 2].mean()) + rng.normal(0, 0.05) * (xs.max() - xs.min() + 1)
    half_w = 0.5 * (xs.max() - xs.min() + 1) * rng.uniform(0.8, 1.4)
    half_h = max(1.0, half_w * rng.uniform(0.08, 0.25))
    m = np.zeros((h, w), np.float32)
    cv2.ellipse(m, (int(round(cx)), int(ys.max())), (int(max(1, half_w)), int(half_h)), 0, 0,
                360, 1.0, -1)
    soft = np.asarray(cv2.GaussianBlur(m, (0, 0), max(0.8, half_h)), np.float32)
    dark = np.float32(rng.uniform(0.1, 0.35))
    return np.asarray(bg * (1 - dark * soft)[..., None], np.float32)
