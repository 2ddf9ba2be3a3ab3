"""LoDE: localisation and dimensions estimation from two masks (DESIGN §4).

The container is modelled as a shape of revolution about the world vertical
through its centroid: circumferences at heights ``z`` (every ``dz_m``), each
with ``n_angles`` points. For every height the radius shrinks from a
hypothesis ``r_max_m`` in coarse steps until all the circumference's points,
projected with both cameras' 3×4 matrices, lie inside both masks; a binary
search then refines it between the last failing and the first passing step.
Everything is evaluated at once (heights × radii × angles as one array).
Heights where no radius fits are empty; the container is the longest run of
non-empty heights nearest the centroid, with the visual-hull "caps" (radius
collapsing faster than ``max_slope`` per unit height at the ends) trimmed.

Outputs a frozen :class:`LodeResult`: width profile (z, r) in the container
frame (centre of the axis extent, z up), widths, height, volume by slicing
and the sparse point cloud.

>>> import numpy as np
>>> from replay.calibration import from_extrinsics
>>> from perception.silhouette import render_revolution_mask
>>> K = np.array([[900.0, 0, 640], [0, 900, 360], [0, 0, 1]])
>>> cams = [from_extrinsics(K, *look_at_for_doc(a)) for a in (-0.5, 0.5)]
>>> prof = np.array([[-0.05, 0.03], [0.05, 0.04]])
>>> masks = [render_revolution_mask(prof, np.array([0, 0, 0.05]), c) for c in cams]
>>> res = estimate(masks[0], masks[1], cams[0].projection, cams[1].projection,
...                np.array([0.0, 0.0, 0.05]))
>>> round(res.height_m, 2), round(res.width_max_m, 2)
(0.1, 0.08)
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from replay.containers import volume_from_profile_ml

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclasses.dataclass(frozen=True)
class LodeConfig:
    """Search parameters, metres."""

    dz_m: float = 0.002
    half_range_m: float = 0.15  # heights searched: centroid z ± this
    r_max_m: float = 0.08  # radius hypothesis
    r_min_m: float = 0.0015  # smallest radius that counts as "container here"
    n_radii: int = 16  # coarse shrink steps
    n_refine: int = 5  # binary-search iterations after the coarse step
    n_angles: int = 24
    max_slope: float = 1.0  # |dr/dz| above which end heights are hull caps
    cloud_angles: int = 24  # points per ring of the output cloud
    refine_axis: bool = True  # search the axis position around the centroid


@dataclasses.dataclass(frozen=True)
class LodeResult:
    """LoDE estimate. Lengths in m, volume in mL.

    ``center_m`` (3,) world position of the middle of the axis extent;
    ``profile_m`` (H, 2) rows (z_m, radius_m) in the container frame (z up,
    origin ``center_m``); ``points_m`` (N, 3) the sparse cloud in the same
    frame. ``ok`` is False when no height fitted (widths NaN, empty arrays).
    """

    ok: bool
    center_m: FloatArray
    profile_m: FloatArray
    points_m: FloatArray
    width_top_m: float
    width_bottom_m: float
    width_max_m: float
    height_m: float
    volume_ml: float

    @property
    def dimensions(self) -> FloatArray:
        """(width_top, width_bottom, width_max, height) m and volume mL, as logged."""
        return np.array(
            [self.width_top_m, self.width_bottom_m, self.width_max_m, self.height_m, self.volume_ml]
        )


def failed(center_m: FloatArray) -> LodeResult:
    """A result for 'no container found'."""
    nan = float("nan")
    return LodeResult(
        False, np.asarray(center_m, float), np.zeros((0, 2)), np.zeros((0, 3)), nan, nan, nan,
        nan, nan,
    )  # fmt: skip


def _inside(mask: BoolArray, u: NDArray[np.float32], v: NDArray[np.float32]) -> BoolArray:
    """Whether pixels (u, v) fall on True mask pixels (False outside the image or NaN)."""
    h, w = mask.shape
    # pixel centres at integer coordinates (OpenCV / CCM convention)
    with np.errstate(invalid="ignore"):
        ok = (u >= -0.5) & (v >= -0.5) & (u < w - 0.5) & (v < h - 0.5)
    ui = np.where(ok, u + 0.5, 0).astype(np.intp)
    vi = np.where(ok, v + 0.5, 0).astype(np.intp)
    inside: BoolArray = ok & mask.ravel()[vi * w + ui]
    return inside


def _cos_sin(n: int) -> FloatArray:
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.stack([np.cos(ang), np.sin(ang)], axis=1)


def _circle_pixels(
    projs: tuple[FloatArray, FloatArray],
    axis_xy: FloatArray,
    z: FloatArray,
    r: FloatArray,
    cos_sin: FloatArray,
) -> list[tuple[NDArray[np.float32], NDArray[np.float32]]]:
    """Per view, pixel coordinates (u, v) (..., A) of circles at heights z (...) of radii r
    (same shape) about vertical axes through ``axis_xy`` ((2,) or (..., 2)).

    Uses that a circle point projects linearly in (1, z, r cos, r sin):
    h = P·[a_x, a_y, z, 1] + r (cos θ P[:, 0] + sin θ P[:, 1]).
    """
    rr = r.astype(np.float32)[..., None]
    ax = np.broadcast_to(np.asarray(axis_xy, float), (*r.shape, 2))
    zz = np.broadcast_to(np.asarray(z, float), r.shape)
    out = []
    for p in projs:
        b64 = ax[..., 0:1] * p[:, 0] + ax[..., 1:2] * p[:, 1] + zz[..., None] * p[:, 2] + p[:, 3]
        bz = b64.astype(np.float32)[..., None, :]  # (..., 1, 3)
        ring = (cos_sin @ p[:, :2].T).astype(np.float32)  # (A, 3)
        hw = bz[..., 2] + rr * ring[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(hw > 0, 1.0 / hw, np.nan).astype(np.float32)
            out.append(((bz[..., 0] + rr * ring[:, 0]) * inv, (bz[..., 1] + rr * ring[:, 1]) * inv))
    return out


def _circle_points_on(
    masks: tuple[BoolArray, BoolArray],
    projs: tuple[FloatArray, FloatArray],
    axis_xy: FloatArray,
    z: FloatArray,
    r: FloatArray,
    cos_sin: FloatArray,
) -> list[BoolArray]:
    """Per view, whether each point of each circle (see :func:`_circle_pixels`) falls on
    that view's mask: bool (..., A)."""
    pixels = _circle_pixels(projs, axis_xy, z, r, cos_sin)
    return [_inside(mask, u, v) for mask, (u, v) in zip(masks, pixels, strict=True)]


def _circle_inside(
    masks: tuple[BoolArray, BoolArray],
    projs: tuple[FloatArray, FloatArray],
    axis_xy: FloatArray,
    z: FloatArray,
    r: FloatArray,
    cos_sin: FloatArray,
) -> BoolArray:
    """Whether all points of each circle fall inside the masks, in both views."""
    a, b = _circle_points_on(masks, projs, axis_xy, z, r, cos_sin)
    out: BoolArray = np.asarray(a.all(axis=-1) & b.all(axis=-1))  # an array even for 1-D
    return out


def fit_radii(
    mask1: BoolArray,
    mask2: BoolArray,
    p1: FloatArray,
    p2: FloatArray,
    axis_xy: FloatArray,
    z_m: FloatArray,
    config: LodeConfig,
) -> FloatArray:
    """Largest radius (shrunk from ``r_max_m``) at each world height ``z_m`` (H,) whose
    circle about the vertical through ``axis_xy`` projects inside both masks; 0 = none."""
    c = config
    cs = _cos_sin(c.n_angles)
    masks = (np.asarray(mask1, bool), np.asarray(mask2, bool))
    projs = (np.asarray(p1, float), np.asarray(p2, float))
    out = np.zeros(len(z_m))
    # heights where even the smallest circle misses a mask hold no container
    live = _circle_inside(masks, projs, axis_xy, z_m, np.full(len(z_m), c.r_min_m), cs)
    if not live.any():
        return out
    z_live = z_m[live]
    radii = np.linspace(c.r_max_m, c.r_min_m, c.n_radii)  # descending: the shrink steps
    zz = np.broadcast_to(z_live[:, None], (len(z_live), c.n_radii))
    rr = np.broadcast_to(radii[None, :], zz.shape)
    ok = _circle_inside(masks, projs, axis_xy, zz, rr, cs)  # (H, R)
    first = np.argmax(ok, axis=1)  # r_min always passes on live heights
    lo = radii[first]
    hi = radii[np.maximum(first - 1, 0)]
    for _ in range(c.n_refine):
        mid = 0.5 * (lo + hi)
        passed = _circle_inside(masks, projs, axis_xy, z_live, mid, cs)
        lo = np.where(passed, mid, lo)
        hi = np.where(passed, hi, mid)
    out[live] = lo
    return out


def refine_axis(
    mask1: BoolArray,
    mask2: BoolArray,
    p1: FloatArray,
    p2: FloatArray,
    axis_xy: FloatArray,
    z_m: FloatArray,
    config: LodeConfig,
    steps_m: tuple[tuple[float, int], ...] = ((0.0015, 2), (0.0005, 1)),
) -> FloatArray:
    """Move the vertical axis (x, y) m on shrinking grids to maximise the summed radii
    fitted at heights ``z_m`` (a circle off the true axis must shrink by the offset).

    ``steps_m`` lists (grid step m, half-width in steps): the default searches a 5×5
    grid of ±3 mm then a 3×3 grid of ±0.5 mm around the best."""
    c = config
    cs = _cos_sin(c.n_angles)
    masks = (np.asarray(mask1, bool), np.asarray(mask2, bool))
    projs = (np.asarray(p1, float), np.asarray(p2, float))
    best = np.asarray(axis_xy, float).copy()
    n_iter = c.n_refine + 2
    for step, half in steps_m:
        k = np.arange(-half, half + 1, dtype=float)
        grid = np.stack(np.meshgrid(k, k), -1).reshape(-1, 2)
        centre = len(grid) // 2
        zz = np.broadcast_to(np.asarray(z_m, float), (len(grid), len(z_m)))
        axes = (best + step * grid)[:, None, :]  # (G, 1, 2)
        lo = np.zeros(zz.shape)
        hi = np.full(zz.shape, c.r_max_m)
        for _ in range(n_iter):
            mid = 0.5 * (lo + hi)
            passed = _circle_inside(masks, projs, axes, zz, mid, cs)
            lo = np.where(passed, mid, lo)
            hi = np.where(passed, hi, mid)
        scores = lo.sum(axis=1)
        # keep the centre on ties so the axis does not drift
        if scores.max() > scores[centre] + 1e-9:
            best = best + step * grid[int(np.argmax(scores))]
    return best


def _extent(r: FloatArray, i_center: int, dz: float, max_slope: float) -> tuple[int, int] | None:
    """Index range [a, b] of the container along the heights, or None."""
    filled = r > 0
    if not filled.any():
        return None
    idx = np.flatnonzero(filled)
    # runs of consecutive filled heights
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[idx[0], idx[breaks + 1]]
    ends = np.r_[idx[breaks], idx[-1]]
    lengths = ends - starts
    gap = np.minimum(abs(starts - i_center), abs(ends - i_center))
    dist = np.where((starts <= i_center) & (i_center <= ends), 0, gap)
    best = int(np.lexsort((-lengths, dist))[0])
    a, b = int(starts[best]), int(ends[best])
    # trim visual-hull caps: radius collapsing steeply towards an end, over one step
    # (1.5 × max_slope) or over w steps (max_slope)
    w = 3
    rise, jump = max_slope * dz * w, 1.5 * max_slope * dz
    while b - a > 2 * w and (r[b - w] - r[b] > rise or r[b - 1] - r[b] > jump):
        b -= 1
    while b - a > 2 * w and (r[a + w] - r[a] > rise or r[a + 1] - r[a] > jump):
        a += 1
    return a, b


def _occluded_only(
    masks: tuple[BoolArray, BoolArray], occluders: tuple[BoolArray, BoolArray] | None
) -> tuple[BoolArray, BoolArray] | None:
    """Occluder pixels outside the masks per view, or None when there are none."""
    if occluders is None:
        return None
    occ = tuple(np.asarray(o, bool) & ~m for o, m in zip(occluders, masks, strict=True))
    return (occ[0], occ[1]) if any(o.any() for o in occ) else None


def fill_hidden(r: FloatArray, hidden: BoolArray, a: int, b: int) -> tuple[int, int, FloatArray]:
    """Resolve heights whose radius an occluder allowed (``hidden``) on the run [a, b]:
    the run's ends move in to the first and last seen heights (an end behind a hand is not
    measured), and hidden heights between are interpolated from the seen ones, never above
    the occluder-allowed radius. Returns (a, b, radii). Pure."""
    seen = np.flatnonzero(~hidden[a : b + 1]) + a
    if seen.size == 0:
        return a, b, r
    a, b = int(seen[0]), int(seen[-1])
    out = r.copy()
    inner = np.arange(a, b + 1)
    out[a : b + 1] = np.minimum(np.interp(inner, seen, r[seen]), r[a : b + 1])
    return a, b, out


def estimate(
    mask1: BoolArray,
    mask2: BoolArray,
    p1: FloatArray,
    p2: FloatArray,
    centroid_m: FloatArray,
    config: LodeConfig | None = None,
    occluders: tuple[BoolArray, BoolArray] | None = None,
) -> LodeResult:
    """Run LoDE on two boolean masks with projection matrices ``p1``, ``p2`` (3×4).

    ``centroid_m`` (3,) is the triangulated container centre (world, m): the
    axis is the vertical through it and heights are searched around it.
    ``occluders``: per view, pixels known to be in front of the container (the
    hands, :func:`perception.occlusion.hand_occlusion_mask`). They cannot refute
    a circle, so the search runs on mask ∪ occluder; heights whose circle then
    touches occluder pixels are *hidden* — the run is trimmed to the heights seen at
    both ends and hidden heights between are interpolated (:func:`fill_hidden`).
    A hand across the middle of a glass no longer cuts it in two.
    """
    c = config or LodeConfig()
    centroid = np.asarray(centroid_m, dtype=np.float64).reshape(3)
    if not np.isfinite(centroid).all():
        return failed(centroid)
    occ = _occluded_only((np.asarray(mask1, bool), np.asarray(mask2, bool)), occluders)
    if occ is not None:
        mask1, mask2 = np.asarray(mask1, bool) | occ[0], np.asarray(mask2, bool) | occ[1]
    n = int(round(2 * c.half_range_m / c.dz_m)) + 1
    z = centroid[2] - c.half_range_m + c.dz_m * np.arange(n)
    axis = centroid[:2]
    if c.refine_axis:
        # rough extent from where the thinnest circle fits, then move the axis
        cs = _cos_sin(c.n_angles)
        thin = np.full(n, c.r_min_m)
        live = _circle_inside((mask1, mask2), (p1, p2), axis, z, thin, cs)
        rough = _extent(live.astype(np.float64) * c.r_min_m, n // 2, c.dz_m, np.inf)
        if rough is not None:
            a, b = rough
            sample = np.unique(np.linspace(a + (b - a) // 10, b - (b - a) // 10, 12).astype(int))
            axis = refine_axis(mask1, mask2, p1, p2, axis, z[sample], c)
    r = fit_radii(mask1, mask2, p1, p2, axis, z, c)
    span = _extent(r, n // 2, c.dz_m, c.max_slope)
    if span is None:
        return failed(centroid)
    a, b = span
    if occ is not None:
        on_a, on_b = _circle_points_on(occ, (p1, p2), axis, z, r, _cos_sin(c.n_angles))
        hidden = (r > 0) & (on_a.any(axis=-1) | on_b.any(axis=-1))  # touches an occluder
        a, b, r = fill_hidden(r, hidden, a, b)
    z_run, r_run = z[a : b + 1], r[a : b + 1]
    # the rings are mid-slab samples: the solid spans half a step beyond each end
    z_bot, z_top = z_run[0] - c.dz_m / 2, z_run[-1] + c.dz_m / 2
    mid = 0.5 * (z_bot + z_top)
    center = np.array([axis[0], axis[1], mid])
    zc = z_run - mid
    prof_z = np.r_[z_bot - mid, zc, z_top - mid]
    prof_r = np.r_[r_run[0], r_run, r_run[-1]]
    profile = np.stack([prof_z, prof_r], axis=1)
    ang = np.linspace(0.0, 2 * np.pi, c.cloud_angles, endpoint=False)
    pts = np.stack(
        [
            (r_run[:, None] * np.cos(ang)).ravel(),
            (r_run[:, None] * np.sin(ang)).ravel(),
            np.repeat(zc, len(ang)),
        ],
        axis=1,
    )
    return LodeResult(
        ok=True,
        center_m=center,
        profile_m=profile,
        points_m=pts,
        # an end ring may straddle the rim: take the widest of the last three
        width_top_m=float(2 * r_run[-3:].max()),
        width_bottom_m=float(2 * r_run[:3].max()),
        width_max_m=float(2 * r_run.max()),
        height_m=float(z_top - z_bot),
        volume_ml=volume_from_profile_ml(prof_z, prof_r),
    )


def look_at_for_doc(azimuth_rad: float) -> tuple[FloatArray, FloatArray]:
    """Board → camera (R, t) of a camera 0.8 m from the origin at ``azimuth_rad``,
    0.3 m up, looking at (0, 0, 0.05). For examples and tests."""
    eye = np.array([0.8 * np.sin(azimuth_rad), -0.8 * np.cos(azimuth_rad), 0.3])
    return look_at(eye, np.array([0.0, 0.0, 0.05]))


def look_at(eye_m: FloatArray, target_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Board → camera (R, t) of an OpenCV camera at ``eye_m`` looking at ``target_m``
    with the world z axis up in the image."""
    fwd = np.asarray(target_m, float) - np.asarray(eye_m, float)
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    r = np.stack([right, down, fwd])  # rows: camera axes in world
    return r, -r @ np.asarray(eye_m, float)


def profile_mesh(profile_m: FloatArray, n_angles: int = 32) -> tuple[FloatArray, NDArray[np.int64]]:
    """Watertight triangle mesh of a width profile (H, 2) rows (z, r): rings plus two
    cap centres → (vertices (H·A + 2, 3) m, triangles (F, 3), outward-facing)."""
    prof = np.asarray(profile_m, dtype=np.float64)
    h = len(prof)
    if h < 2:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    ang = np.linspace(0.0, 2 * np.pi, n_angles, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    verts = np.concatenate(
        [
            np.column_stack(
                [
                    (prof[:, 1:2] * ring[:, 0]).ravel(),
                    (prof[:, 1:2] * ring[:, 1]).ravel(),
                    np.repeat(prof[:, 0], n_angles),
                ]
            ),
            [[0.0, 0.0, prof[0, 0]], [0.0, 0.0, prof[-1, 0]]],
        ]
    )
    i = np.arange(h - 1)[:, None] * n_angles
    j = np.arange(n_angles)[None, :]
    jn = (j + 1) % n_angles
    a, b, c, d = i + j, i + jn, i + n_angles + jn, i + n_angles + j
    side = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
    bot, top = h * n_angles, h * n_angles + 1
    last = (h - 1) * n_angles
    caps = np.concatenate(
        [
            np.stack([np.full(n_angles, bot), jn[0], j[0]], -1),
            np.stack([np.full(n_angles, top), last + j[0], last + jn[0]], -1),
        ]
    )
    return verts, np.concatenate([side, caps]).astype(np.int64)
