"""True shapes of the eight containers C1–C8 as solids of revolution (pure functions).

Every stage that needs the *real* container (the synthetic renderer, the
simulator's true body, ground truth for perception) takes it from here, so
the shapes are defined once. Lengths are metres, volumes mL.

Frames
------
*Profile frame*: z from the container's base (z = 0 on the table) up to the
rim (z = height), radius from the axis. *Container frame*: the same axes
shifted so the origin is the **centroid** = the point on the axis at half
height (the centre of the bounding cylinder, which is what a triangulated
mask centroid estimates; it is not the centre of mass). This is the frame of
``replay.dataset.GroundTruth.container_points_m`` and of LoDE's point cloud.

Shapes
------
* Cups C1–C4, C7: a frustum from the bottom width to the top width, walls of
  constant thickness, and a base whose thickness is chosen so that the inner
  (brim-full) volume equals the catalogue capacity where the catalogue
  dimensions allow it.
* Stemmed glasses C5 (wine), C6 (flute), C8 (cocktail): a foot of the
  catalogue's bottom width, a stem, and a bowl whose outer radius grows as
  ``R·u^k`` (u = fraction of the bowl height) up to the rim. The bowl's base
  height is solved so the inner volume equals the catalogue capacity for a
  nominal ``k``; when that would put the bowl below the stem's minimum, the
  exponent ``k`` is solved instead.

Capacities (``shape.capacity_ml``, ours, vs the catalogue; annotations and
masses always use the catalogue value ``ContainerSpec.capacity_ml``)::

    C1 520 / 520   C2 ~167 / 185 (*)   C3 ~187 / 202 (*)   C4 296 / 296
    C5 363 / 363   C6 128 / 128        C7 600 / 600        C8 220 / 220

(*) the catalogue's outer dimensions of C2 and C3 enclose less than the
catalogue capacity (a frustum 69/42/72 mm holds 178 mL outside), so their
thinnest base still leaves them ~10 % and ~7 % short. See :func:`capacity_report`.

>>> from replay.container_shape import container_shape, filling_height_m
>>> s = container_shape("C1")
>>> round(s.height_m, 3), round(s.width_max_m, 3)
(0.119, 0.098)
>>> abs(s.capacity_ml - 520.0) < 1.0
True
>>> 0.0 < filling_height_m(s, 0.5) < filling_height_m(s, 0.9) < s.height_m
True
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
from numpy.typing import NDArray

from replay.containers import CONTAINERS, ContainerSpec, volume_from_profile_ml

FloatArray = NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class ContainerShape:
    """Outer and inner profiles of revolution of one container, profile frame (z from base).

    ``outer_z_m``/``outer_r_m``: outer surface from the base (z = 0) to the rim,
    z strictly increasing. ``inner_z_m``/``inner_r_m``: the cavity from its
    bottom to the rim. ``capacity_ml``: inner volume up to the rim (ours).
    """

    container_id: str
    outer_z_m: FloatArray
    outer_r_m: FloatArray
    inner_z_m: FloatArray
    inner_r_m: FloatArray
    capacity_ml: float
    catalog_capacity_ml: float

    @property
    def height_m(self) -> float:
        """Total height, m."""
        return float(self.outer_z_m[-1])

    @property
    def centroid_z_m(self) -> float:
        """Height of the container-frame origin above the base, m (half the height)."""
        return 0.5 * self.height_m

    @property
    def cavity_bottom_z_m(self) -> float:
        """Height of the inside bottom above the base, m."""
        return float(self.inner_z_m[0])

    @property
    def width_max_m(self) -> float:
        """Largest outer diameter, m."""
        return float(2.0 * self.outer_r_m.max())

    def outer_radius_at(self, z_m: FloatArray | float) -> FloatArray:
        """Outer radius at heights ``z_m`` (profile frame), m; 0 outside [0, height]."""
        r = np.interp(np.asarray(z_m, float), self.outer_z_m, self.outer_r_m, 0.0, 0.0)
        return np.asarray(r, dtype=np.float64)

    def inner_radius_at(self, z_m: FloatArray | float) -> FloatArray:
        """Cavity radius at heights ``z_m`` (profile frame), m; 0 below the cavity."""
        r = np.interp(np.asarray(z_m, float), self.inner_z_m, self.inner_r_m, 0.0, 0.0)
        return np.asarray(r, dtype=np.float64)


# ------------------------------------------------------------------ parameters
@dataclasses.dataclass(frozen=True)
class _CupParams:
    wall_m: float
    min_base_m: float


@dataclasses.dataclass(frozen=True)
class _StemmedParams:
    wall_m: float
    bowl_bottom_m: float  # glass thickness under the cavity
    foot_m: float  # foot thickness
    stem_r_m: float
    k_nominal: float  # bowl exponent r = R u^k
    bowl_base_min_m: float
    bowl_base_max_m: float


_PARAMS: dict[str, _CupParams | _StemmedParams] = {
    "C1": _CupParams(wall_m=0.0012, min_base_m=0.0012),  # red plastic cup
    "C2": _CupParams(wall_m=0.0008, min_base_m=0.0008),  # small white paper cup
    "C3": _CupParams(wall_m=0.0008, min_base_m=0.0008),  # small transparent plastic cup
    "C4": _CupParams(wall_m=0.0035, min_base_m=0.0035),  # green glass tumbler
    "C7": _CupParams(wall_m=0.0012, min_base_m=0.0012),  # beer cup (plastic)
    "C5": _StemmedParams(0.0015, 0.004, 0.004, 0.0040, 0.30, 0.025, 0.08),  # wine glass
    "C6": _StemmedParams(0.0015, 0.005, 0.004, 0.0035, 0.40, 0.030, 0.10),  # flute
    "C8": _StemmedParams(0.0020, 0.004, 0.004, 0.0040, 0.85, 0.030, 0.10),  # cocktail
}

_N_BOWL = 160  # samples along a bowl profile


# ------------------------------------------------------------------ builders
def _cup_profiles(
    spec: ContainerSpec, p: _CupParams, base_m: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    h, rb, rt = spec.height_m, spec.width_bottom_m / 2, spec.width_top_m / 2
    n = 24
    oz = np.linspace(0.0, h, n)
    orr = rb + (rt - rb) * oz / h
    iz = np.linspace(base_m, h, n)
    ir = rb + (rt - rb) * iz / h - p.wall_m
    return oz, orr, iz, ir


def _bowl_u(n: int) -> FloatArray:
    # Quadratic spacing: dense near the bowl's bottom where u**k is steep.
    return np.linspace(0.0, 1.0, n) ** 2


def _stemmed_profiles(
    spec: ContainerSpec, p: _StemmedParams, bowl_base_m: float, k: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    h = spec.height_m
    r_foot, r_rim = spec.width_bottom_m / 2, spec.width_top_m / 2
    r_stem = p.stem_r_m
    # Foot: a disc with a bevelled top that narrows into the stem.
    foot_z = [0.0, p.foot_m * 0.5, p.foot_m, p.foot_m + 0.004, p.foot_m + 0.008]
    foot_r = [r_foot, r_foot, r_foot * 0.55, r_stem * 1.8, r_stem]
    u = _bowl_u(_N_BOWL)
    bowl_z = bowl_base_m + u * (h - bowl_base_m)
    bowl_r = np.maximum(r_stem, r_rim * u**k)
    stem_top = bowl_z[0]
    keep = bowl_z > foot_z[-1] + 1e-4
    oz = np.concatenate([foot_z, [min(stem_top, bowl_z[keep][0] - 1e-4)], bowl_z[keep]])
    orr = np.concatenate([foot_r, [r_stem], bowl_r[keep]])
    oz, idx = np.unique(oz, return_index=True)
    orr = orr[idx]
    cav0 = bowl_base_m + p.bowl_bottom_m
    r_in = r_rim - p.wall_m
    iz = cav0 + u * (h - cav0)
    ir = r_in * u**k
    return oz, orr, iz, ir


def _solve_monotone(f: object, lo: float, hi: float, target: float, iters: int = 60) -> float:
    """Bisection for f(x) = target with f monotone on [lo, hi] (either direction)."""
    fn = f  # typed loosely to keep the helper tiny
    f_lo = fn(lo)  # type: ignore[operator]
    increasing = fn(hi) > f_lo  # type: ignore[operator]
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        value = fn(mid)  # type: ignore[operator]
        if (value < target) == increasing:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@cache
def container_shape(container_id: str) -> ContainerShape:
    """The true shape of ``container_id`` (C1–C8); KeyError for an unknown id."""
    spec = CONTAINERS[container_id]
    p = _PARAMS[container_id]
    target = spec.capacity_ml
    if isinstance(p, _CupParams):

        def vol_cup(base: float) -> float:
            _, _, iz, ir = _cup_profiles(spec, p, base)
            return volume_from_profile_ml(iz, ir)

        hi = 0.4 * spec.height_m
        if vol_cup(p.min_base_m) <= target:
            base = p.min_base_m
        elif vol_cup(hi) >= target:
            base = hi
        else:
            base = _solve_monotone(vol_cup, p.min_base_m, hi, target)
        profiles = _cup_profiles(spec, p, base)
    else:
        sp = p

        def vol_base(zb: float) -> float:
            _, _, iz, ir = _stemmed_profiles(spec, sp, zb, sp.k_nominal)
            return volume_from_profile_ml(iz, ir)

        def vol_k(k: float, zb: float) -> float:
            _, _, iz, ir = _stemmed_profiles(spec, sp, zb, k)
            return volume_from_profile_ml(iz, ir)

        lo, hi = sp.bowl_base_min_m, sp.bowl_base_max_m
        k = sp.k_nominal
        if vol_base(lo) < target:  # bowl cannot be deep enough: make it rounder
            zb = lo
            k = _solve_monotone(lambda kk: vol_k(kk, lo), 0.03, sp.k_nominal, target)
        elif vol_base(hi) > target:  # bowl too big even when short: make it pointier
            zb = hi
            k = _solve_monotone(lambda kk: vol_k(kk, hi), sp.k_nominal, 3.0, target)
        else:
            zb = _solve_monotone(vol_base, lo, hi, target)
        profiles = _stemmed_profiles(spec, sp, zb, k)
    oz, orr, iz, ir = (np.asarray(a, np.float64) for a in profiles)
    return ContainerShape(
        container_id, oz, orr, iz, ir, volume_from_profile_ml(iz, ir), spec.capacity_ml
    )


def capacity_report() -> dict[str, tuple[float, float]]:
    """Per container: (our brim-full capacity, catalogue capacity), mL."""
    return {
        cid: (container_shape(cid).capacity_ml, spec.capacity_ml)
        for cid, spec in CONTAINERS.items()
    }


# ------------------------------------------------------------------ filling
def _cumulative_volume_ml(shape: ContainerShape, n: int = 400) -> tuple[FloatArray, FloatArray]:
    z = np.linspace(shape.cavity_bottom_z_m, shape.height_m, n)
    r = shape.inner_radius_at(z)
    seg = np.pi * np.diff(z) / 3.0 * (r[:-1] ** 2 + r[:-1] * r[1:] + r[1:] ** 2) * 1e6
    return z, np.concatenate([[0.0], np.cumsum(seg)])


def filling_height_m(shape: ContainerShape, level: float) -> float:
    """Height above the base (profile frame, m) of the surface of a filling at level λ.

    λ is the fraction of *our* brim-full capacity, so a 90 % filling looks 90 %
    full; the volume is sliced with the same frusta as
    :func:`replay.containers.volume_from_profile_ml`. λ = 0 → the cavity bottom.
    """
    if not 0.0 <= level <= 1.0:
        raise ValueError(f"filling level {level} outside [0, 1]")
    z, cum = _cumulative_volume_ml(shape)
    return float(np.interp(level * cum[-1], cum, z))


def filling_volume_ml(shape: ContainerShape, height_m: float) -> float:
    """Cavity volume below ``height_m`` (profile frame), mL."""
    z = np.linspace(shape.cavity_bottom_z_m, min(height_m, shape.height_m), 200)
    if z[-1] <= z[0]:
        return 0.0
    return volume_from_profile_ml(z, shape.inner_radius_at(z))


def filling_profile(shape: ContainerShape, level: float) -> tuple[FloatArray, FloatArray]:
    """Profile (z from base, radius) of the filling body at level λ, m; empty for λ = 0."""
    top = filling_height_m(shape, level)
    if top <= shape.cavity_bottom_z_m + 1e-5:
        return np.zeros(0), np.zeros(0)
    z = np.linspace(shape.cavity_bottom_z_m, top, 48)
    return z, shape.inner_radius_at(z)


# ------------------------------------------------------------------ profiles and points
def shell_profile(shape: ContainerShape) -> tuple[FloatArray, FloatArray]:
    """Closed (z, r) cross-section of the container wall: outer up, rim, inner down."""
    z = np.concatenate([[0.0], shape.outer_z_m, shape.inner_z_m[::-1], [shape.cavity_bottom_z_m]])
    r = np.concatenate([[0.0], shape.outer_r_m, shape.inner_r_m[::-1], [0.0]])
    return z, r


def surface_points(shape: ContainerShape, n_heights: int = 40, n_angles: int = 36) -> FloatArray:
    """Points on the outer surface, container frame (centroid-relative, z up), m, (N, 3).

    Rings at ``n_heights`` evenly spaced heights from base to rim, ``n_angles``
    points each, plus the rim ring; deterministic.
    """
    z = np.linspace(0.0, shape.height_m, n_heights)
    r = shape.outer_radius_at(z)
    r[-1] = shape.outer_r_m[-1]
    theta = np.linspace(0.0, 2 * np.pi, n_angles, endpoint=False)
    pts = np.stack(
        [
            (r[:, None] * np.cos(theta)[None, :]).ravel(),
            (r[:, None] * np.sin(theta)[None, :]).ravel(),
            np.repeat(z - shape.centroid_z_m, n_angles),
        ],
        axis=1,
    )
    return pts.astype(np.float64)


def width_profile_m(shape: ContainerShape, n: int = 100) -> FloatArray:
    """Rows (z_m, radius_m) of the outer profile in the container frame, (n, 2)."""
    z = np.linspace(0.0, shape.height_m, n)
    return np.stack([z - shape.centroid_z_m, shape.outer_radius_at(z)], axis=1)
