"""Cues for the container's pixels that do not depend on its appearance.

The segmenter (:mod:`perception.segmentation`) only knows what things look like, and
real footage looks unlike our renders (a clear glass looks like whatever is behind it).
Three facts of the scene hold whatever the container looks like; each is a pure
function here, and :func:`fuse_cues` combines them with the network's probabilities
(3, h, w) at the segmenter's resolution (1/``scale`` of the frame):

- **the holding hand** (:func:`grip_prior`): a held container is where the hand's
  fingers close. From the 21 2D keypoints of a hand (OpenPose layout, px) the grip
  centre is the mean of the finger joints beyond the knuckles (PIP, DIP, tips and the
  thumb's IP/tip), and the prior an upright Gaussian there, ``grip_sigma_palm`` palm
  lengths wide (palm = wrist to middle knuckle) and ``grip_elongation`` times taller
  (a container is taller than the hand is wide). Each hand is weighted by how much the
  network's objects in its grip are container rather than jug
  (:func:`holding_weights`: in CCM the other hand pours from the jug), and in
  :func:`fuse_cues` the container's odds are multiplied by ``1 + grip_gain · prior``;
  optionally (``hand_suppress``, off by default) the hand's own pixels
  (:func:`hand_pixels`: its bones, drawn thick) are taken for hand, not container.
- **the table plane** (:func:`ray_segments`): in the calibrated world frame (the
  calibration board on the table, z up, DESIGN §5) containers and the jug stand on or
  above the table top ``z = 0`` and inside a working volume (:class:`Workspace`). A
  pixel whose ray never enters that volume (the floor below the table's edge, the wall
  far above it) sees no container.
- **stereo consistency** (:func:`epipolar_lookup`, :func:`stereo_support`): a pixel of
  the container in view 1 is the image of a 3D point on its ray, inside the working
  volume; that point projects into view 2 somewhere on the ray's epipolar segment, and
  view 2 must see an object (or a hand that hides it) somewhere on that segment. The
  support of a pixel is the largest object probability of the other view along the
  segment — the visual-hull agreement of the
  two masks, at the network's resolution. Pixels without support are scaled down to
  ``stereo_floor`` of their object probability.

The lookups depend only on the calibrations and the frame size: :class:`StereoCue` is
built once per recording (the segments of every pixel) and expands a pixel's lookup row
(up to ``stereo_samples`` other-view pixels) when the pixel is first active, so the cost
follows the objects' area, not the frame's.

>>> import numpy as np
>>> kp = np.full((21, 2), np.nan); kp[0] = (40, 60); kp[9] = (40, 40)
>>> kp[[6, 7, 8, 10, 11, 12]] = (52, 32)
>>> prior = grip_prior(kp[None], (24, 32), scale=4)  # the object in this hand's grip
>>> prior.shape, int(np.argmax(prior.max(axis=0))), round(float(prior.max()), 2)
((24, 32), 13, 1.0)
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
WRIST, MIDDLE_MCP = 0, 9
GRIP_JOINTS = (3, 4, 6, 7, 8, 10, 11, 12, 14, 15, 16, 18, 19, 20)
"""Finger joints beyond the knuckles (thumb IP and tip; PIP, DIP and tip of the others):
where a gripping hand's fingers close around the container."""
MIN_GRIP_JOINTS = 4
OUTSIDE = -1
"""Lookup index of a ray sample that the other camera does not see (outside its image or
behind it); its support is ``CueParams.outside_support`` (0 by default: the visual hull of
two views is bounded by both cameras' fields of view)."""
MISSING = -2
"""Lookup index of a sample slot where the ray has left the working volume."""


@dataclasses.dataclass(frozen=True)
class Workspace:
    """Where containers and the jug can be: an axis-aligned box of the world frame
    (calibration board on the table, z up, m); its floor is the table plane (a small
    margin below z = 0 absorbs calibration error)."""

    lo_m: tuple[float, float, float] = (-0.6, -0.6, -0.03)
    hi_m: tuple[float, float, float] = (0.6, 0.6, 0.7)


@dataclasses.dataclass(frozen=True)
class CueParams:
    """Weights of the cues in :func:`fuse_cues` (0 gain / floor 1 switches a cue off)."""

    grip_gain: float = 3.0  # object odds × (1 + gain · prior) at the grip
    grip_sigma_palm: float = 1.0  # horizontal std of the grip prior, × palm length
    grip_elongation: float = 1.6  # vertical std ÷ horizontal std
    hand_suppress: float = 0.0  # container probability removed on the hand's own pixels
    # (off: in 2D a finger behind a glass cannot be told from one in front of it; on the
    # sample renders 0.8 cut the tracked IoU 0.88 -> 0.78 and lost the container at the
    # handover, for +0.01 on the real frames — see benchmarks/README.md)
    finger_width_of_palm: float = 0.25  # bone thickness of those pixels, × palm length
    stereo_floor: float = 0.2  # object probability kept where the other view gives no support
    stereo_samples: int = 160  # at most this many other-view pixels per epipolar segment
    stereo_tolerance_px: int = 1  # other view's object map dilated by this (low-res px)
    outside_support: float = 0.0  # support of ray points the other camera does not see
    workspace: Workspace = dataclasses.field(default_factory=Workspace)


# ------------------------------------------------------------------------------ the hand
def palm_length_px(hand_xy: FloatArray) -> float:
    """Wrist to middle knuckle (px) of one hand's keypoints (21, 2); when either is
    missing, the spread of the visible keypoints / 2; NaN with fewer than 2 keypoints."""
    xy = np.asarray(hand_xy, np.float64)[:, :2]
    ok: NDArray[np.bool_] = np.asarray(np.isfinite(xy).all(axis=1), bool)
    if ok[WRIST] and ok[MIDDLE_MCP]:
        return float(np.linalg.norm(xy[MIDDLE_MCP] - xy[WRIST]))
    if ok.sum() < 2:
        return float("nan")
    pts = xy[ok]
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))) / 2


def grip_centre_px(hand_xy: FloatArray) -> FloatArray:
    """Where one hand's fingers close (x, y px): mean of its visible :data:`GRIP_JOINTS`;
    NaN×2 with fewer than :data:`MIN_GRIP_JOINTS` of them."""
    xy = np.asarray(hand_xy, np.float64)[list(GRIP_JOINTS), :2]
    ok = np.isfinite(xy).all(axis=1)
    if ok.sum() < MIN_GRIP_JOINTS:
        return np.full(2, np.nan)
    return np.asarray(xy[ok].mean(axis=0), np.float64)


def grip_priors(hands_px: FloatArray, shape_lowres: tuple[int, int], scale: int,
                sigma_palm: float = 1.0, elongation: float = 1.6) -> NDArray[np.float32]:
    """Per hand, the prior (n_hands, h, w) in [0, 1] that a low-res pixel belongs to the
    object the hand holds: an upright Gaussian at the hand's :func:`grip_centre_px`, std
    ``sigma_palm`` × palm length across and ``elongation`` times that vertically.
    ``hands_px``: (..., 21, 2 or 3) full-resolution keypoints, NaN = missing; ``scale``:
    the low-res reduction. A hand without a usable grip gives zeros. Pure."""
    h, w = shape_lowres
    kp = np.asarray(hands_px, np.float64)
    if kp.size == 0:
        return np.zeros((0, h, w), np.float32)
    kp = kp.reshape(-1, 21, kp.shape[-1])[..., :2]
    out = np.zeros((len(kp), h, w), np.float32)
    ys = np.arange(h) * scale + (scale - 1) / 2.0
    xs = np.arange(w) * scale + (scale - 1) / 2.0
    for i, hand in enumerate(kp):
        c = grip_centre_px(hand)
        palm = palm_length_px(hand)
        if not (np.isfinite(c).all() and np.isfinite(palm) and palm > 1.0):
            continue
        sx = sigma_palm * palm
        sy = elongation * sx
        # within 4 std only (exp(-8) ≈ 3e-4 beyond): the cost is the hand's, not the frame's
        c0, c1 = np.searchsorted(xs, [c[0] - 4 * sx, c[0] + 4 * sx])
        r0, r1 = np.searchsorted(ys, [c[1] - 4 * sy, c[1] + 4 * sy])
        if c1 <= c0 or r1 <= r0:
            continue
        gx = np.exp(-0.5 * ((xs[c0:c1] - c[0]) / sx) ** 2)
        gy = np.exp(-0.5 * ((ys[r0:r1] - c[1]) / sy) ** 2)
        out[i, r0:r1, c0:c1] = np.outer(gy, gx)
    return out


def grip_prior(hands_px: FloatArray, shape_lowres: tuple[int, int], scale: int,
               sigma_palm: float = 1.0, elongation: float = 1.6) -> NDArray[np.float32]:
    """The largest of :func:`grip_priors` over the hands (h, w); zeros without a usable
    hand. Pure."""
    g = grip_priors(hands_px, shape_lowres, scale, sigma_palm, elongation)
    return g.max(axis=0) if len(g) else np.zeros(shape_lowres, np.float32)


def holding_weights(probs: NDArray[np.float32], priors: NDArray[np.float32],
                    prior_evidence: float = 0.05) -> NDArray[np.float64]:
    """How much each hand holds the *container* rather than the jug (n_hands,) in [0, 1]:
    the network's container share of the object probability inside the hand's grip,
    ``(Σ g·p_c + ε) / (Σ g·(p_c + p_j) + 2ε)`` with ε = ``prior_evidence`` × Σ g (so an
    empty grip, e.g. a clear glass the network misses, is 0.5). ``probs`` (3, h, w),
    ``priors`` (n_hands, h, w) from :func:`grip_priors`. The hand pouring from the jug
    gets ≈ 0: the grip cue then leaves its object to the network. Pure."""
    g = np.asarray(priors, np.float64).reshape(len(priors), -1)
    pc = np.asarray(probs[1], np.float64).ravel()
    pj = np.asarray(probs[2], np.float64).ravel()
    eps = prior_evidence * g.sum(axis=1)
    num = g @ pc + eps
    den = g @ (pc + pj) + 2 * eps
    return np.asarray(np.where(den > 0, num / np.maximum(den, 1e-12), 0.0), np.float64)


def container_grip(probs: NDArray[np.float32], hands_px: FloatArray, scale: int,
                   sigma_palm: float = 1.0, elongation: float = 1.6) -> NDArray[np.float32]:
    """The grip prior of the hands that hold the container (h, w): each hand's
    :func:`grip_priors` map weighted by its :func:`holding_weights`, the largest over the
    hands. Pure."""
    shape = (int(probs.shape[1]), int(probs.shape[2]))
    g = grip_priors(hands_px, shape, scale, sigma_palm, elongation)
    if not len(g):
        return np.zeros(shape, np.float32)
    w = holding_weights(probs, g)
    return np.asarray((g * w[:, None, None].astype(np.float32)).max(axis=0), np.float32)


# ---------------------------------------------------------------- table plane and stereo
def pixel_rays(projection: FloatArray, shape_lowres: tuple[int, int], scale: int
               ) -> tuple[FloatArray, FloatArray]:
    """Camera centre (3,) and unit ray directions (h·w, 3), world frame, of the low-res
    pixels' centres of a camera with 3×4 ``projection`` (full-resolution px)."""
    p = np.asarray(projection, np.float64)
    m, p4 = p[:, :3], p[:, 3]
    minv = np.linalg.inv(m)
    centre = -minv @ p4
    h, w = shape_lowres
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    pix = np.stack([u.ravel() * scale + (scale - 1) / 2.0,
                    v.ravel() * scale + (scale - 1) / 2.0, np.ones(h * w)], axis=1)
    d = pix @ minv.T
    # the direction in front of the camera: depth (third row of P·X) grows along it
    d *= np.sign(d @ m[2])[:, None]
    return centre, d / np.linalg.norm(d, axis=1, keepdims=True)


def ray_segments(projection: FloatArray, shape_lowres: tuple[int, int], scale: int,
                 workspace: Workspace) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Where each low-res pixel's ray crosses the working volume (slab intersection with
    the :class:`Workspace` box): entry and exit points (h·w, 3) world m, and whether it
    crosses at all (h·w,) — False is the table-plane cue: nothing the pixel sees can be a
    container (the points of such rays are zeros). Pure."""
    centre, d = pixel_rays(projection, shape_lowres, scale)
    lo, hi = np.asarray(workspace.lo_m), np.asarray(workspace.hi_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - centre) / d
        t2 = (hi - centre) / d
    near = np.maximum(np.nanmax(np.minimum(t1, t2), axis=1), 0.0)
    far = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = far > near
    a = np.where(hit[:, None], centre + near[:, None] * d, 0.0)
    b = np.where(hit[:, None], centre + far[:, None] * d, 0.0)
    return a, b, hit


@dataclasses.dataclass(frozen=True)
class EpipolarSegments:
    """Per low-res pixel of the ``from`` view (h·w rows): where the image of the part of
    its ray inside the working volume lies in the ``to`` view — its start ``start_px``
    and extent ``delta_px`` (float32 (h·w, 2), ``to``-view low-res px), its number of
    samples ``n_samples`` (h·w,), whether the ``to`` camera sees the segment in front
    (``front``) and whether the ray crosses the volume behind it (``behind``). The cheap
    per-pixel part of :func:`epipolar_lookup`; :func:`segment_samples` expands rows of it
    into lookup rows (only the rows needed, see :class:`StereoCue`)."""

    start_px: NDArray[np.float32]
    delta_px: NDArray[np.float32]
    n_samples: NDArray[np.int64]
    front: NDArray[np.bool_]
    behind: NDArray[np.bool_]
    shape_to: tuple[int, int]
    scale_to: int
    max_samples: int


def epipolar_segments(p_from: FloatArray, p_to: FloatArray, shape_from: tuple[int, int],
                      scale_from: int, shape_to: tuple[int, int], scale_to: int,
                      workspace: Workspace, max_samples: int = 160) -> EpipolarSegments:
    """The epipolar segments of every low-res pixel of the ``from`` view in the ``to``
    view (see :class:`EpipolarSegments` and :func:`epipolar_lookup`). Pure."""
    a, b, hit = ray_segments(p_from, shape_from, scale_from, workspace)
    p = np.asarray(p_to, np.float64)
    ha, hb = a @ p[:, :3].T + p[:, 3], b @ p[:, :3].T + p[:, 3]
    front = hit & (ha[:, 2] > 0) & (hb[:, 2] > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ua = np.where(front[:, None], ha[:, :2] / ha[:, 2:3], 0.0) / scale_to
        ub = np.where(front[:, None], hb[:, :2] / hb[:, 2:3], 0.0) / scale_to
    length = np.linalg.norm(ub - ua, axis=1)
    n = np.clip(np.ceil(length).astype(np.int64) + 1, 2, max_samples)
    return EpipolarSegments(ua.astype(np.float32), (ub - ua).astype(np.float32), n, front,
                            hit & ~front, shape_to, scale_to, max_samples)


def segment_samples(seg: EpipolarSegments, rows: NDArray[np.intp] | None = None
                    ) -> NDArray[np.int32]:
    """Lookup rows (len(rows), ``max_samples``) int32 of :func:`epipolar_lookup` for the
    ``from``-view pixels ``rows`` (flat indices; None = all): the same values as the full
    lookup's rows, bit for bit (element-wise arithmetic only). Pure."""
    sl = slice(None) if rows is None else rows
    n, front = seg.n_samples[sl], seg.front[sl]
    start, delta = seg.start_px[sl], seg.delta_px[sl]
    k = np.arange(seg.max_samples)[None, :]
    frac = (k / np.maximum(n - 1, 1)[:, None]).astype(np.float32)
    used = (k < n[:, None]) & front[:, None]
    u = start[:, 0:1] + frac * delta[:, 0:1]
    v = start[:, 1:2] + frac * delta[:, 1:2]
    h, w = seg.shape_to
    # low-res pixel j covers full-res [j·s, (j+1)·s): centre-based coordinates + 0.5
    col = np.floor(u + 0.5 / seg.scale_to)
    row = np.floor(v + 0.5 / seg.scale_to)
    seen = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    idx = np.full(used.shape, MISSING, np.int32)
    idx[used] = OUTSIDE
    ok = used & seen
    idx[ok] = (row[ok] * w + col[ok]).astype(np.int32)
    idx[seg.behind[sl], 0] = OUTSIDE  # the volume part of the ray is behind the other camera
    return idx


def epipolar_lookup(p_from: FloatArray, p_to: FloatArray, shape_from: tuple[int, int],
                    scale_from: int, shape_to: tuple[int, int], scale_to: int,
                    workspace: Workspace, max_samples: int = 160) -> NDArray[np.int32]:
    """For every low-res pixel of the ``from`` view, the low-res pixels of the ``to`` view
    on its epipolar segment — the image of the part of its ray inside the working volume
    — as flat indices (h·w, ``max_samples``) int32, sampled every low-res pixel along the
    segment (longer segments more sparsely); :data:`OUTSIDE` where the ``to`` camera does
    not see the point (outside its image or behind it), :data:`MISSING` in unused slots
    and for rays that miss the volume. Pure."""
    return segment_samples(epipolar_segments(p_from, p_to, shape_from, scale_from,
                                             shape_to, scale_to, workspace, max_samples))


def _support_map(other_object_prob: NDArray[np.float32],
                 other_unknown: NDArray[np.bool_] | None, tolerance_px: int,
                 outside: float) -> NDArray[np.float32]:
    """The other view's object probability as :func:`stereo_support` reads it (dilated,
    1 on unknown pixels), flat, followed by the two slots of :func:`_slots`."""
    prob = np.asarray(other_object_prob, np.float32)
    if tolerance_px > 0:
        k = np.ones((2 * tolerance_px + 1, 2 * tolerance_px + 1), np.uint8)
        prob = np.asarray(cv2.dilate(prob, k), np.float32)
    if other_unknown is not None:
        prob = np.asarray(np.where(other_unknown, np.float32(1.0), prob), np.float32)
    return np.concatenate([prob.ravel(), np.array([outside, 0.0], np.float32)])


def _slots(lookup: NDArray[np.int32], n_pixels: int) -> NDArray[np.int32]:
    """Lookup entries as indices into :func:`_support_map`: a pixel is itself,
    :data:`OUTSIDE` the ``outside`` slot (``n_pixels``), :data:`MISSING` the 0 slot
    (``n_pixels + 1``)."""
    return np.asarray(np.where(lookup >= 0, lookup, n_pixels - 1 - lookup), np.int32)


def _lookup_of_slots(slots: NDArray[np.int32], n_pixels: int) -> NDArray[np.int32]:
    """The inverse of :func:`_slots`."""
    return np.asarray(np.where(slots < n_pixels, slots, n_pixels - 1 - slots), np.int32)


def stereo_support(lookup: NDArray[np.int32], other_object_prob: NDArray[np.float32],
                   shape_from: tuple[int, int],
                   other_unknown: NDArray[np.bool_] | None = None,
                   tolerance_px: int = 1,
                   active: NDArray[np.bool_] | None = None,
                   outside: float = 0.0) -> NDArray[np.float32]:
    """Support (h, w) in [0, 1] of each pixel of one view by the other view: the largest
    object probability of the other view (dilated by ``tolerance_px`` low-res px for
    calibration and quantisation error) along the pixel's epipolar segment
    (``lookup`` from :func:`epipolar_lookup`). A sample that falls on ``other_unknown``
    pixels (e.g. a hand in front of the container) counts as 1 (it cannot refute), one
    the other camera does not see as ``outside``; a ray outside the working volume gets
    0. With
    ``active`` (h, w) only those pixels are computed (the others get 1: the cost is
    then proportional to the object's area, not the frame's). Pure."""
    flat = _support_map(other_object_prob, other_unknown, tolerance_px, outside)
    n_pixels = flat.size - 2
    if active is None:
        return np.asarray(flat[_slots(lookup, n_pixels)].max(axis=1).reshape(shape_from),
                          np.float32)
    sel = np.flatnonzero(np.asarray(active).ravel())
    out = np.ones(shape_from[0] * shape_from[1], np.float32)
    out[sel] = flat[_slots(lookup[sel], n_pixels)].max(axis=1)
    return out.reshape(shape_from)


class StereoCue:
    """The stereo cue of one calibrated pair at one low-res frame size (build once per
    recording with :meth:`build`); :meth:`supports` gives both views' supports.

    The epipolar segments of every pixel are computed at build time; their lookup rows
    (:func:`segment_samples`, ``max_samples`` indices each) only when a pixel is first
    active, and then kept: a frame costs in proportion to the object's area and a
    recording in proportion to the area its objects ever covered, not to the frame's
    (the results equal :func:`stereo_support` on the full :attr:`lookups`, tested)."""

    def __init__(self, segments: tuple[EpipolarSegments, EpipolarSegments],
                 shape_lowres: tuple[int, int], tolerance_px: int = 1,
                 outside_support: float = 0.0, min_object_prob: float = 0.02) -> None:
        self.segments = segments
        self.shape_lowres = shape_lowres
        self.tolerance_px = tolerance_px
        self.outside_support = outside_support
        self.min_object_prob = min_object_prob  # pixels below this are left as they are
        n = shape_lowres[0] * shape_lowres[1]
        # lookup rows as _slots indices; np.empty: memory only for the rows ever filled
        self._slots = [np.empty((n, s.max_samples), np.int32) for s in segments]
        self._filled = [np.zeros(n, bool) for _ in segments]

    @classmethod
    def build(cls, projections: tuple[FloatArray, FloatArray], shape_lowres: tuple[int, int],
              scale: int, params: CueParams | None = None) -> StereoCue:
        """Segments view 1 → 2 and 2 → 1 for frames of ``shape_lowres`` at ``scale``."""
        c = params or CueParams()
        p1, p2 = projections
        args = (shape_lowres, scale, shape_lowres, scale, c.workspace, c.stereo_samples)
        return cls((epipolar_segments(p1, p2, *args), epipolar_segments(p2, p1, *args)),
                   shape_lowres, c.stereo_tolerance_px, c.outside_support)

    def _rows(self, view: int, sel: NDArray[np.intp]) -> NDArray[np.int32]:
        """Lookup rows ``sel`` of view ``view`` as :func:`_slots` indices (filled on
        first use)."""
        filled, slots = self._filled[view], self._slots[view]
        new = sel[~filled[sel]]
        if new.size:
            slots[new] = _slots(segment_samples(self.segments[view], new), filled.size)
            filled[new] = True
        return np.take(slots, sel, axis=0)

    @property
    def lookups(self) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
        """The full lookups view 1 → 2 and 2 → 1 (as :func:`epipolar_lookup`)."""
        every = np.arange(self.shape_lowres[0] * self.shape_lowres[1])
        n = every.size
        return (_lookup_of_slots(self._rows(0, every), n),
                _lookup_of_slots(self._rows(1, every), n))

    def _support(self, view: int, object_prob: NDArray[np.float32],
                 other_prob: NDArray[np.float32],
                 other_unknown: NDArray[np.bool_] | None) -> NDArray[np.float32]:
        flat = _support_map(other_prob, other_unknown, self.tolerance_px,
                            self.outside_support)
        sel = np.flatnonzero(np.asarray(object_prob).ravel() >= self.min_object_prob)
        out = np.ones(self.shape_lowres[0] * self.shape_lowres[1], np.float32)
        if sel.size:
            out[sel] = np.take(flat, self._rows(view, sel)).max(axis=1)  # take: ~25 % faster
        return out.reshape(self.shape_lowres)

    def supports(self, object_probs: tuple[NDArray[np.float32], NDArray[np.float32]],
                 unknown: tuple[NDArray[np.bool_] | None, NDArray[np.bool_] | None]
                 = (None, None)) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Support of view 1 by view 2 and of view 2 by view 1 (see :func:`stereo_support`),
        computed where a view's object probability reaches ``min_object_prob`` (1
        elsewhere); ``unknown[v]``: pixels of view v that cannot refute (hands)."""
        p1, p2 = object_probs
        return (self._support(0, p1, p2, unknown[1]), self._support(1, p2, p1, unknown[0]))


def workspace_support(projection: FloatArray, shape_lowres: tuple[int, int], scale: int,
                      workspace: Workspace) -> NDArray[np.float32]:
    """1 where a low-res pixel's ray crosses the working volume, else 0 (h, w): the
    table-plane cue of a single calibrated view. Pure."""
    _, _, hit = ray_segments(projection, shape_lowres, scale, workspace)
    return hit.reshape(shape_lowres).astype(np.float32)


# ------------------------------------------------------------------------- combination
def hand_pixels(hands_px: FloatArray, shape_lowres: tuple[int, int], scale: int,
                width_of_palm: float = 0.25) -> NDArray[np.bool_]:
    """The hands' own pixels (h, w) at low resolution: thick segments along the bones of
    the 21-keypoint skeleton (``width_of_palm`` × palm length), without the convex hull —
    a finger in front of the container is hand, not container (the labels and the
    renders' masks alike show the container around the fingers). Pure."""
    from perception.occlusion import hand_occlusion_mask

    kp = np.asarray(hands_px, np.float64)
    if kp.size == 0:
        return np.zeros(shape_lowres, bool)
    low = kp.reshape(-1, 21, kp.shape[-1])[..., :2] / scale
    return hand_occlusion_mask(low, shape_lowres, width_of_palm=width_of_palm, hull=False)


def fuse_cues(probs: NDArray[np.float32], grip: NDArray[np.float32] | None = None,
              support: NDArray[np.float32] | None = None,
              params: CueParams | None = None,
              hand: NDArray[np.bool_] | None = None) -> NDArray[np.float32]:
    """The network's probabilities (3, h, w: background, container, jug) with the cues:
    the object probability (container + jug) is scaled by
    ``stereo_floor + (1 − stereo_floor) · support`` (container and jug alike), then the
    container's odds are multiplied by ``1 + grip_gain · grip`` (``grip`` from
    :func:`container_grip`: the holding hand's fingers), jug and background sharing the
    rest as before; on the ``hand`` pixels (:func:`hand_pixels`) the container keeps
    ``1 − hand_suppress`` of its probability, the rest going to background. ``None``
    skips a cue. Pure; the result sums to 1 per pixel."""
    c = params or CueParams()
    p = np.asarray(probs, np.float32)
    if support is None and hand is None and (grip is None or c.grip_gain <= 0):
        return p.copy()
    out = p.copy()
    if support is not None:
        keep = c.stereo_floor + (1.0 - c.stereo_floor) * np.clip(support, 0, 1)
        out[1] = p[1] * keep
        out[2] = p[2] * keep
    if grip is not None and c.grip_gain > 0:
        pc = np.clip(out[1], 0.0, 1.0 - 1e-6)
        odds = pc / (1.0 - pc) * (1.0 + c.grip_gain * np.clip(grip, 0, 1))
        new = odds / (1.0 + odds)
        rest = (1.0 - new) / np.maximum(1.0 - pc, 1e-6)  # jug's share of the rest is kept
        out[1] = new
        out[2] = out[2] * rest
    if hand is not None and c.hand_suppress > 0:
        out[1] = np.where(hand, out[1] * (1.0 - c.hand_suppress), out[1])
    out[0] = 1.0 - out[1] - out[2]
    return np.asarray(out, np.float32)
