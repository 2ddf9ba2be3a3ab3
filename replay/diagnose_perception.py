"""Perception-side failure detectors: wrong object tracked, hand-pose failures, and
perception–simulation mismatch. Pure functions ``Episode -> list[Finding]``.

>>> import numpy as np
>>> square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
>>> round(overlap_fraction(square, square + [5, 0]), 2)
0.49
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from replay import schema
from replay.findings import Finding, channel, grasp_frame, hand_points, merge_close, runs
from replay.log import Episode
from replay.thresholds import DEFAULT_THRESHOLDS, Thresholds

F64 = NDArray[np.float64]
_Detector = TypeVar("_Detector", bound=Callable[..., list[Finding]])


def _quiet(fn: _Detector) -> _Detector:
    """Silence numpy's all-NaN warnings: missing keypoints are data here, not errors."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> list[Finding]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
_RASTER_PX = 128  # polygons are rasterised on a grid of at most this many cells a side


def _valid_polygon(poly: Any) -> F64 | None:
    arr = np.asarray(poly, dtype=np.float64).reshape(-1, 2) if poly is not None else None
    if arr is None or len(arr) < 3 or np.isnan(arr).any():
        return None
    return arr


def _rasterise(polys: list[F64]) -> NDArray[np.bool_]:
    """Fill polygons (px) on one common coarse grid covering all of them (even-odd rule):
    (len(polys), rows, columns) cells.

    A cell (centre ``xs[i]``, ``ys[r]``) is inside when an odd number of edges cross
    scanline ``r`` to its right (``xs[i] < x_at``). Per crossing only its column ``k``
    (the count of cell centres left of it) is noted, and a cumulative parity along the
    row gives every cell's: O(crossings + rows × columns), not edges × cells. The edges
    of all the polygons go through each step at once.
    """
    start = np.concatenate(polys)
    lo, hi = start.min(axis=0), start.max(axis=0)
    step = max(float(np.max(hi - lo)) / _RASTER_PX, 1e-9)
    nx, ny = (int(n) + 1 for n in np.ceil((hi - lo) / step))
    xs = lo[0] + (np.arange(nx) + 0.5) * step
    ys = lo[1] + (np.arange(ny) + 0.5) * step
    # each vertex's successor around its own polygon
    nxt = np.arange(1, len(start) + 1)
    ends = np.cumsum([len(p) for p in polys])
    nxt[ends - 1] = ends - np.array([len(p) for p in polys])
    owner = np.repeat(np.arange(len(polys)), [len(p) for p in polys])
    x0, y0 = start[:, 0], start[:, 1]
    x1, y1 = x0[nxt], y0[nxt]
    keep = y0 != y1  # horizontal edges cross no scanline
    x0, y0, x1, y1, owner = x0[keep], y0[keep], x1[keep], y1[keep], owner[keep]
    # the scanlines an edge crosses (min(y) <= ys < max(y)) are one run of rows
    first = np.searchsorted(ys, np.minimum(y0, y1), side="left")
    count = np.searchsorted(ys, np.maximum(y0, y1), side="left") - first
    edge = np.repeat(np.arange(len(x0)), count)
    row = first[edge] + np.arange(len(edge)) - np.repeat(np.cumsum(count) - count, count)
    x_at = x0[edge] + (ys[row] - y0[edge]) * ((x1 - x0) / (y1 - y0))[edge]
    k = np.searchsorted(xs, x_at, side="left")  # cells with xs < x_at
    cell = (owner[edge] * ny + row) * (nx + 1) + k
    odd = (np.bincount(cell, minlength=len(polys) * ny * (nx + 1)) & 1).astype(np.uint8)
    acc = np.bitwise_xor.accumulate(odd.reshape(len(polys), ny, nx + 1), axis=2)
    # parity of the crossings at columns > i: the row's parity xor that of columns <= i
    inside: NDArray[np.bool_] = (acc[:, :, -1:] ^ acc[:, :, :nx]).astype(bool)
    return inside


def overlap_fraction(tracked: F64, other: F64) -> float:
    """Fraction of the tracked polygon's area that lies inside ``other`` (both px)."""
    a, b = _rasterise([tracked, other])
    area = int(a.sum())
    return float((a & b).sum() / area) if area else 0.0


def _by_frame(ch: Any) -> dict[int, Any]:
    return {int(f): v for f, v in zip(ch.frames, ch.values, strict=True)} if ch else {}


def _wrong_object_gt(ep: Episode, th: Thresholds) -> list[Finding]:
    findings = []
    for view in schema.VIEWS:
        tracked = channel(ep, schema.CONTAINER_MASK, view=view)
        gt_c = _by_frame(channel(ep, schema.GT_CONTAINER_MASK, view=view))
        gt_j = _by_frame(channel(ep, schema.GT_JUG_MASK, view=view))
        if tracked is None or not gt_c:
            continue
        frames, on_c, on_j = [], [], []
        for f, poly in zip(tracked.frames, tracked.values, strict=True):
            t, c = _valid_polygon(poly), _valid_polygon(gt_c.get(int(f)))
            if t is None or c is None:
                continue
            j = _valid_polygon(gt_j.get(int(f)))
            frames.append(int(f))
            on_c.append(overlap_fraction(t, c))
            # the jug only matters where the container is not tracked (saves half the work)
            on_j.append(overlap_fraction(t, j) if j is not None and (
                on_c[-1] < th.min_container_overlap_1) else 0.0)
        if not frames:
            continue
        c_arr, j_arr = np.array(on_c), np.array(on_j)
        wrong = (c_arr < th.min_container_overlap_1) & ((j_arr > c_arr) | (c_arr < 0.05))
        for a, b in merge_close(runs(wrong, th.min_run_frames), 2):
            on_jug = float(j_arr[a:b + 1].mean())
            findings.append(Finding(
                "wrong_object", frames[a], frames[b], "error",
                f"{view}: tracked mask is {'on the jug' if on_jug > 0.3 else 'off the container'}"
                f" for {b - a + 1} frames (ground-truth masks)",
                {"view": view, "method": "gt_mask_overlap",
                 "mean_overlap_container_1": float(c_arr[a:b + 1].mean()),
                 "mean_overlap_jug_1": on_jug, "n_frames": b - a + 1},
            ))
    return findings


def _hand_centroids(ep: Episode) -> dict[str, dict[int, F64]]:
    out: dict[str, dict[int, F64]] = {}
    for side in schema.SIDES:
        found = hand_points(ep, side, (schema.HAND_KEYPOINTS, schema.HAND_KEYPOINTS_RAW))
        if found is None:
            continue
        frames, kp, _ = found
        out[side] = {int(f): k for f, k in zip(frames, kp, strict=True)
                     if np.isfinite(k).all(axis=1).sum() >= 5}
    return out


def _min_distance(points: F64, c: F64) -> float:
    d = np.linalg.norm(points - c, axis=-1)
    return float(np.nanmin(d)) if np.isfinite(d).any() else float("nan")


def _wrong_object_consistency(ep: Episode, th: Thresholds) -> list[Finding]:
    """Without ground truth: tracked size jumps, or the object moving with the other hand
    (frames where the hands are swapped are left to the hand-pose detector)."""
    findings: list[Finding] = []
    _, swapped_frames = _swaps(ep, th)
    for view in schema.VIEWS:
        box = channel(ep, schema.CONTAINER_BOX, view=view)
        if box is None or len(box.frames) < 4:
            continue
        b = np.asarray(box.values, dtype=np.float64).reshape(-1, 4)
        x0, y0, x1, y1 = b.T  # CONTAINER_BOX: x0, y0, x1, y1 px
        w, h = x1 - x0, y1 - y0
        area, aspect = w * h, w / np.where(h > 0, h, np.nan)
        bad = np.zeros(len(b), dtype=bool)
        for i in range(1, len(b)):
            prev = slice(max(0, i - 15), i)
            ref_a, ref_r = np.nanmedian(area[prev]), np.nanmedian(aspect[prev])
            if not (np.isfinite(area[i]) and np.isfinite(ref_a) and ref_a > 0):
                continue
            ratio = max(area[i] / ref_a, ref_a / area[i])
            r_ratio = max(aspect[i] / ref_r, ref_r / aspect[i]) if ref_r > 0 else 1.0
            bad[i] = ratio > th.size_jump_ratio_1 or r_ratio > th.size_jump_ratio_1
        for a, e in merge_close(runs(bad, 1), 2):
            findings.append(Finding(
                "wrong_object", int(box.frames[a]), int(box.frames[e]), "warn",
                f"{view}: tracked box size/shape jumped (x{th.size_jump_ratio_1:g}+ vs recent)",
                {"view": view, "method": "size_consistency", "n_frames": e - a + 1},
            ))
    cen = channel(ep, schema.CONTAINER_CENTROID) or channel(ep, schema.CONTAINER_CENTROID_RAW)
    hands = _hand_centroids(ep)
    if cen is None or len(hands) == 0:
        return findings
    frames = np.asarray(cen.frames)
    c = np.asarray(cen.values, dtype=np.float64).reshape(-1, 3)
    dist = {s: np.array([_min_distance(hands[s][int(f)], c[i]) if int(f) in hands[s] else np.nan
                         for i, f in enumerate(frames)]) for s in hands}
    tail = slice(int(len(frames) * 0.8), None)
    medians = {s: np.nanmedian(d[tail]) if np.isfinite(d[tail]).any() else np.inf
               for s, d in dist.items()}
    handing = min(medians, key=lambda s: medians[s])
    gt = ep.metadata.get("ground_truth") if isinstance(ep.metadata, dict) else None
    if isinstance(gt, dict) and gt.get("handover_hand") in hands:
        handing = str(gt["handover_hand"])
    other = next((s for s in hands if s != handing), None)
    jump = np.r_[0.0, np.linalg.norm(np.diff(c, axis=0), axis=1)]
    jump_bad = np.nan_to_num(jump) > th.centroid_jump_m
    follows = np.zeros(len(frames), dtype=bool)
    if other is not None:
        with np.errstate(invalid="ignore"):
            follows = (dist[other] < th.follows_other_hand_m) & (
                dist[handing] > th.away_from_handing_hand_m)
    follows &= ~np.isin(frames, sorted(swapped_frames))
    for a, e in merge_close(runs(follows, th.min_run_frames), 2):
        findings.append(Finding(
            "wrong_object", int(frames[a]), int(frames[e]), "error",
            f"tracked object moves with the {other} hand, not the handing ({handing}) hand",
            {"method": "hand_consistency", "handing_hand": handing,
             "distance_to_other_hand_m": float(np.nanmedian(dist[other][a:e + 1])),  # type: ignore[index]
             "distance_to_handing_hand_m": float(np.nanmedian(dist[handing][a:e + 1])),
             "n_frames": e - a + 1},
        ))
    for a, e in merge_close(runs(jump_bad, 1), 2):
        teleport = float(jump[a:e + 1].max()) > 3 * th.centroid_jump_m  # no hand moves so fast
        findings.append(Finding(
            "wrong_object", int(frames[a]), int(frames[e]), "error" if teleport else "warn",
            f"tracked centroid jumped {float(jump[a:e + 1].max()):.2f} m in one frame",
            {"method": "motion_consistency", "max_jump_m": float(jump[a:e + 1].max())},
        ))
    return findings


@_quiet
def detect_wrong_object(ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """Tracking the wrong object (e.g. the jug).

    With ground-truth masks: the tracked mask's overlap with the GT container
    mask stays below ``th.min_container_overlap_1`` (and is larger on the jug).
    Without: the tracked box's size or aspect jumps, the centroid teleports, or
    it moves with the other hand rather than the one that hands it over.
    """
    has_gt = any(channel(ep, schema.GT_CONTAINER_MASK, view=v) is not None for v in schema.VIEWS)
    return _wrong_object_gt(ep, th) if has_gt else _wrong_object_consistency(ep, th)


def _bones_m(kp: F64) -> F64:
    edges = np.array(schema.HAND_SKELETON)
    return np.asarray(np.linalg.norm(kp[:, edges[:, 0]] - kp[:, edges[:, 1]], axis=-1))


def _hand_findings(side: str, frames: NDArray[np.int64], kp: F64, path: str,
                   th: Thresholds) -> tuple[list[Finding], NDArray[np.bool_]]:
    findings = []
    finite = np.isfinite(kp).all(axis=2)
    missing = finite.mean(axis=1) < (1 - th.missing_fraction_1)
    seen = np.flatnonzero(~missing)
    ev = {"side": side, "entity": path}
    if seen.size:
        idx = np.arange(len(frames))
        interior = missing & (idx > seen[0]) & (idx < seen[-1])
        for a, b in runs(interior, th.min_run_frames):
            findings.append(Finding("hand_missing", int(frames[a]), int(frames[b]),
                                    "warn" if b - a < 15 else "error",
                                    f"{side} hand keypoints missing for {b - a + 1} frames",
                                    {**ev, "n_frames": b - a + 1}))
    bones = _bones_m(kp)
    with np.errstate(invalid="ignore"):
        extent = np.nanmax(kp, axis=1) - np.nanmin(kp, axis=1) if kp.size else kp
        too_long = np.nanmax(np.where(np.isfinite(bones), bones, 0), axis=1) > th.max_bone_m
        too_short = (np.where(np.isfinite(bones), bones, 1.0) < th.min_bone_m).any(axis=1)
        too_big = np.linalg.norm(np.nan_to_num(extent), axis=1) > th.max_hand_extent_m
    bad = (too_long | too_short | too_big) & ~missing
    for a, b in runs(bad, 1):
        worst = float(np.nanmax(bones[a:b + 1]))
        findings.append(Finding("hand_implausible", int(frames[a]), int(frames[b]),
                                "error" if b - a >= 4 else "warn",
                                f"{side} hand has implausible bone lengths (longest {worst:.3f} m)",
                                {**ev, "longest_bone_m": worst, "limit_m": th.max_bone_m}))
    step = np.full(len(frames), np.nan)
    if len(frames) > 1:
        consecutive = np.diff(frames) == 1
        disp = np.nanmedian(np.linalg.norm(np.diff(kp, axis=0), axis=2), axis=1)
        step[1:] = np.where(consecutive, disp, np.nan)
    with np.errstate(invalid="ignore"):
        jumping = step > th.keypoint_jump_m
    return findings, jumping


def _swaps(ep: Episode, th: Thresholds) -> tuple[list[Finding], set[int]]:
    """Hands swapped: the cross assignment (left↔right) explains motion or GT far better."""
    pts = {s: hand_points(ep, s, (schema.HAND_KEYPOINTS, schema.HAND_KEYPOINTS_RAW))
           for s in schema.SIDES}
    if pts["left"] is None or pts["right"] is None:
        return [], set()
    cl = {int(f): np.nanmean(k, axis=0) for f, k in zip(pts["left"][0], pts["left"][1],
                                                      strict=True) if np.isfinite(k).any()}
    cr = {int(f): np.nanmean(k, axis=0) for f, k in zip(pts["right"][0], pts["right"][1],
                                                      strict=True) if np.isfinite(k).any()}
    gt = {s: channel(ep, schema.GT_HAND_KEYPOINTS, side=s) for s in schema.SIDES}
    frames = sorted(set(cl) & set(cr))
    swapped = np.zeros(len(frames), dtype=bool)
    method = "temporal"
    if gt["left"] is not None and gt["right"] is not None:
        method = "ground_truth"
        gl, gr = (_by_frame(gt["left"]), _by_frame(gt["right"]))
        for i, f in enumerate(frames):
            if f in gl and f in gr:
                a, b = np.nanmean(gl[f], axis=0), np.nanmean(gr[f], axis=0)
                keep = np.linalg.norm(cl[f] - a) + np.linalg.norm(cr[f] - b)
                cross = np.linalg.norm(cl[f] - b) + np.linalg.norm(cr[f] - a)
                swapped[i] = cross < th.swap_ratio_1 * keep
    else:
        state = False
        for i in range(1, len(frames)):
            f0, f1 = frames[i - 1], frames[i]
            if f1 - f0 == 1:
                keep = np.linalg.norm(cl[f1] - cl[f0]) + np.linalg.norm(cr[f1] - cr[f0])
                cross = np.linalg.norm(cl[f1] - cr[f0]) + np.linalg.norm(cr[f1] - cl[f0])
                if keep > th.keypoint_jump_m and cross < th.swap_ratio_1 * keep:
                    state = not state
            swapped[i] = state
    findings = []
    flagged: set[int] = set()
    for a, b in runs(swapped, 1):
        flagged.update(frames[a:b + 2])
        findings.append(Finding("hands_swapped", frames[a], frames[b], "error",
                                f"left and right hands swapped for {b - a + 1} frames",
                                {"method": method, "n_frames": b - a + 1}))
    return findings, flagged


@_quiet
def detect_hand_pose_failures(ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """Hand-pose failures per hand: keypoints missing mid-episode, implausible bone lengths,
    jumping keypoints (median displacement above ``th.keypoint_jump_m`` per frame), and
    left/right swapped (by ground truth when logged, else by motion)."""
    findings, swapped_frames = _swaps(ep, th)
    for side in schema.SIDES:
        found = hand_points(ep, side, (schema.HAND_KEYPOINTS, schema.HAND_KEYPOINTS_RAW))
        if found is None:
            continue
        frames, kp, path = found
        more, jumping = _hand_findings(side, frames, kp, path, th)
        findings += more
        jumping &= ~np.isin(frames, list(swapped_frames))
        for a, b in merge_close(runs(jumping, 1), 2):
            findings.append(Finding("hand_jump", int(frames[a]), int(frames[b]), "warn",
                                    f"{side} hand keypoints jumped between frames",
                                    {"side": side, "entity": path, "n_frames": b - a + 1,
                                     "limit_m_per_frame": th.keypoint_jump_m}))
    return sorted(findings, key=lambda f: (f.frame_start, f.kind))


@_quiet
def detect_perception_sim_mismatch(
    ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS
) -> list[Finding]:
    """Hand and container far apart at the handover (the frames before the grasp, or the
    last frames when no grasp): the simulated container floats away from the person's hand."""
    container = channel(ep, schema.SIM_CONTAINER_POSE)
    if container is not None and len(container.frames):
        cpos = {int(f): np.asarray(v, np.float64)[:3]
                for f, v in zip(container.frames, container.values, strict=True)}
        source = container.entity.path
    else:
        cen = channel(ep, schema.CONTAINER_CENTROID)
        if cen is None:
            return []
        cpos = {int(f): np.asarray(v, np.float64).reshape(3)
                for f, v in zip(cen.frames, cen.values, strict=True)}
        source = cen.entity.path
    hands = {}
    for side in schema.SIDES:
        found = hand_points(ep, side, (schema.SIM_HAND_KEYPOINTS, schema.HAND_KEYPOINTS))
        if found is not None:
            hands[side] = {int(f): k for f, k in zip(found[0], found[1], strict=True)}
    if not hands or not cpos:
        return []
    end = grasp_frame(ep)
    if end is None and ep.truncated:
        return []  # cut before the grasp: the log's last frames are not the handover
    common = sorted(f for f in cpos if any(f in h for h in hands.values()))
    if not common:
        return []
    end = common[-1] if end is None else end
    window = [f for f in common if end - th.handover_window_frames <= f <= end]
    per_hand = {s: np.array([_min_distance(h[f], cpos[f]) if f in h else np.nan for f in window])
                for s, h in hands.items()}
    medians = {s: float(np.nanmedian(d)) if np.isfinite(d).any() else np.inf
               for s, d in per_hand.items()}
    handing = min(medians, key=lambda s: medians[s])
    # nearest of both hands (a left/right swap is the hand-pose detector's business), only
    # where the handing hand is seen (a missing hand is not a mismatch)
    nearest = np.fmin.reduce(np.stack(list(per_hand.values())), axis=0)
    dist = np.where(np.isnan(per_hand[handing]), np.nan, nearest)
    with np.errstate(invalid="ignore"):
        far = dist > th.hand_container_far_m
    findings = []
    for a, b in runs(far, th.min_run_frames):
        findings.append(Finding(
            "perception_sim_mismatch", window[a], window[b], "error",
            f"container {float(np.median(dist[a:b + 1])):.2f} m from the nearest hand at the "
            "handover",
            {"container_entity": source, "handing_hand": handing,
             "median_distance_m": float(np.median(dist[a:b + 1])),
             "max_distance_m": float(np.max(dist[a:b + 1])), "limit_m": th.hand_container_far_m},
        ))
    return findings
