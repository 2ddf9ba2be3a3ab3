"""Colours and procedural textures of the synthetic scene (pure, seeded).

Textures are RGB uint8 arrays made from a fixed-seed generator so every
process draws the same pixels; :func:`write_texture` stores one as a PNG for
PyBullet's ``loadTexture``.

>>> wood(64, 32, variant=0).shape
(32, 64, 3)
>>> bool(np.array_equal(filling_texture("rice"), filling_texture("rice")))
True
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

UInt8Image = NDArray[np.uint8]


@dataclasses.dataclass(frozen=True)
class ContainerLook:
    """How a container is drawn: body colour, and for transparent ones the opacity
    ``alpha`` (0 = invisible, 1 = opaque) and the silhouette edge opacity."""

    rgba: tuple[float, float, float, float]
    transparent: bool
    alpha: float = 1.0
    edge_alpha: float = 1.0


CONTAINER_LOOKS: dict[str, ContainerLook] = {
    "C1": ContainerLook((0.78, 0.08, 0.10, 1.0), False),  # red cup
    "C2": ContainerLook((0.93, 0.93, 0.91, 1.0), False),  # small white cup
    "C3": ContainerLook((0.86, 0.90, 0.93, 1.0), True, 0.22, 0.65),  # small transparent cup
    "C4": ContainerLook((0.25, 0.62, 0.35, 1.0), True, 0.45, 0.85),  # green glass
    "C5": ContainerLook((0.88, 0.92, 0.95, 1.0), True, 0.20, 0.70),  # wine glass
    "C6": ContainerLook((0.88, 0.92, 0.95, 1.0), True, 0.20, 0.70),  # flute
    "C7": ContainerLook((0.90, 0.90, 0.86, 1.0), True, 0.25, 0.65),  # beer cup (clear plastic)
    "C8": ContainerLook((0.88, 0.92, 0.95, 1.0), True, 0.20, 0.70),  # cocktail glass
}

FILLING_RGBA: dict[str, tuple[float, float, float, float]] = {
    "pasta": (1.0, 1.0, 1.0, 1.0),  # colour comes from the texture
    "rice": (1.0, 1.0, 1.0, 1.0),
    "water": (1.0, 1.0, 1.0, 1.0),
}
STREAM_RGBA: dict[str, tuple[float, float, float, float]] = {
    "pasta": (0.93, 0.74, 0.33, 1.0),
    "rice": (0.95, 0.94, 0.88, 1.0),
    "water": (0.62, 0.78, 0.92, 1.0),
}
WATER_ALPHA = 0.55  # water seen through glass is blended with what is behind it
JUG_RGBA = (0.20, 0.36, 0.62, 1.0)
WALL_RGBA = ((0.80, 0.80, 0.76, 1.0), (0.60, 0.68, 0.74, 1.0))
SKIN_RGBA: tuple[tuple[float, float, float, float], ...] = (
    (0.93, 0.75, 0.62, 1.0),
    (0.80, 0.60, 0.45, 1.0),
    (0.62, 0.43, 0.30, 1.0),
    (0.96, 0.82, 0.72, 1.0),
)
SHIRT_RGBA: tuple[tuple[float, float, float, float], ...] = (
    (0.15, 0.17, 0.22, 1.0),
    (0.55, 0.12, 0.15, 1.0),
    (0.30, 0.40, 0.30, 1.0),
    (0.45, 0.45, 0.50, 1.0),
)


def _rng(tag: str) -> np.random.Generator:
    return np.random.default_rng(sum(ord(c) * 131**i for i, c in enumerate(tag)) % 2**32)


def _smooth_noise(rng: np.random.Generator, h: int, w: int, cell: int) -> NDArray[np.float64]:
    """Value noise in [0, 1] with features ~``cell`` px (bilinear upsampling)."""
    gh, gw = h // cell + 2, w // cell + 2
    grid = rng.random((gh, gw))
    y = np.arange(h) / cell
    x = np.arange(w) / cell
    y0, x0 = y.astype(int), x.astype(int)
    fy, fx = (y - y0)[:, None], (x - x0)[None, :]
    a = grid[y0][:, x0]
    b = grid[y0][:, x0 + 1]
    c = grid[y0 + 1][:, x0]
    d = grid[y0 + 1][:, x0 + 1]
    noise: NDArray[np.float64] = (a * (1 - fx) * (1 - fy) + b * fx * (1 - fy)
                                  + c * (1 - fx) * fy + d * fx * fy)  # fmt: skip
    return noise


def wood(width: int = 512, height: int = 256, variant: int = 0) -> UInt8Image:
    """A light wood-grain table texture; ``variant`` 0/1 = two table finishes (CCM b0/b1)."""
    rng = _rng(f"wood{variant}")
    n = _smooth_noise(rng, height, width, 32)
    x = np.arange(width)[None, :]
    grain = 0.5 + 0.5 * np.sin(x / width * 2 * np.pi * 14 + 6.0 * n)
    fine = _smooth_noise(rng, height, width, 3)
    base = np.array([(0.72, 0.55, 0.38), (0.58, 0.60, 0.62)][variant % 2])
    shade = 0.78 + 0.14 * grain[..., None] + 0.08 * fine[..., None]
    return np.clip(base * shade * 255, 0, 255).astype(np.uint8)


def wall(width: int = 256, height: int = 256, variant: int = 0) -> UInt8Image:
    """A plain, slightly mottled background wall (two variants)."""
    rng = _rng(f"wall{variant}")
    n = _smooth_noise(rng, height, width, 24)
    base = np.array([(0.82, 0.82, 0.78), (0.62, 0.70, 0.76)][variant % 2])
    shade = 0.9 + 0.1 * n[..., None]
    return np.clip(base * shade * 255, 0, 255).astype(np.uint8)


def filling_texture(filling: str, size: int = 128) -> UInt8Image:
    """Texture of a filling body: pasta (yellow, large twisted pieces), rice (white,
    fine grains), water (pale blue, soft caustics)."""
    rng = _rng(f"fill-{filling}")
    if filling == "pasta":
        n = _smooth_noise(rng, size, size, 6)
        ridges = 0.5 + 0.5 * np.sin(np.arange(size)[None, :] * 1.3 + 9.0 * n)
        base = np.array([0.93, 0.72, 0.30])
        img = base * (0.55 + 0.45 * ridges[..., None])
        img[n < 0.25] *= 0.55  # gaps between pieces
    elif filling == "rice":
        fine = rng.random((size, size))
        n = _smooth_noise(rng, size, size, 2)
        base = np.array([0.95, 0.93, 0.86])
        img = base * (0.78 + 0.16 * fine[..., None] + 0.06 * n[..., None])
    elif filling == "water":
        n = _smooth_noise(rng, size, size, 16)
        base = np.array([0.45, 0.68, 0.95])
        img = base * (0.88 + 0.12 * n[..., None])
    else:
        raise ValueError(f"no texture for filling {filling!r}")
    return np.clip(img * 255, 0, 255).astype(np.uint8)


def write_texture(image: UInt8Image, path: Path) -> Path:
    """Save an RGB texture as PNG (for ``pybullet.loadTexture``)."""
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(path)
    return path
