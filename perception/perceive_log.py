"""The ``perceive`` runner: run :mod:`perception.perceive` and log every stage.

Writes ``<out>/estimates.npz`` and, unless logging is off, ``<out>/perception.rrd``
and ``.mcap`` (stem ``perception``; :func:`perceive_to_dir` takes another) with
the camera calibrations and the recording's own encoded video packets (re-used
through PyAV demux, never re-encoded), tracked masks as polygons and boxes, 2D
keypoints per view, 3D keypoints raw and filtered, hand poses, centroid raw and
filtered, container pose, LoDE cloud, mesh and dimensions, filling
probabilities per view and fused, the decision and masses — with the ground
truth beside them when the recording has it.
"""

from __future__ import annotations

import dataclasses
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from perception.lode import profile_mesh
from perception.perceive import (
    FrameTrace,
    PerceptionConfig,
    PerceptionResult,
    check_config,
    perceive,
)
from perception.recording import Recording, codec_for_log, open_recording
from replay import schema
from replay.containers import CONTAINERS, parse_ccm_name
from replay.jug import jug_mesh
from replay.log import RunLog
from replay.log.live import LiveConfig
from replay.schema import SIDES, VIEWS, Mesh
from replay.video_packets import iter_packets

FloatArray = NDArray[np.float64]


def mask_polygon(mask: NDArray[np.bool_] | None, scale: int = 1) -> FloatArray | None:
    """Outer contour (N, 2) px of the largest blob of a mask at 1/``scale``; None if empty."""
    import cv2

    if mask is None or not mask.any():
        return None
    contours, _ = cv2.findContours(
        mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    if not contours:
        return None
    big = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
    # low-res pixel i covers full-res [s i, s i + s): its centre is s i + (s - 1) / 2
    return big * scale + (scale - 1) / 2.0


def _gt_record(rec: Recording) -> dict[str, Any]:
    row = dict(rec.annotation or {})
    cid = rec.container_id
    if cid in CONTAINERS:
        spec = CONTAINERS[cid]
        row.setdefault("container_id", cid)
        row.setdefault("width_top_m", spec.width_top_m)
        row.setdefault("width_bottom_m", spec.width_bottom_m)
        row.setdefault("height_m", spec.height_m)
        row.setdefault("capacity_ml", spec.capacity_ml)
        row.setdefault("container_mass_kg", spec.mass_kg)
    try:
        name = parse_ccm_name(rec.recording_id.split("/")[-1])
        row.setdefault("filling_type", name.filling_type)
        row.setdefault("filling_level", name.filling_level)
    except ValueError:
        pass
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in row.items()}


class _Logger:
    """Per-frame logging callback plus the final pass."""

    def __init__(self, log: RunLog, rec: Recording) -> None:
        self.log = log
        self.rec = rec
        self.packets: list[dict[int, list[bytes]]] = []
        codec = codec_for_log(rec)
        for v, view in enumerate(VIEWS):
            cam = schema.entity(schema.CAMERA, view=view)
            log.log_static(cam, rec.calibrations[v])
            by_frame: dict[int, list[bytes]] = defaultdict(list)
            if codec is not None:
                log.log_static(schema.entity(schema.CAMERA_VIDEO, view=view), codec)
                last = 0
                for frame, data, _ in iter_packets(rec.videos[v]):
                    last = max(last, frame)  # decode order, never back in time
                    by_frame[last].append(data)
            self.packets.append(by_frame)
        self.gt = rec.ground_truth(masks=False)
        self.gt_packed: dict[str, Any] = {}
        if self.gt is not None and rec.ground_truth_path is not None:
            with np.load(rec.ground_truth_path) as data:
                self.gt_packed = {k: data[k] for k in ("container_masks", "jug_masks")}
            log.log_static(schema.META_GROUND_TRUTH, _gt_record(rec))
            if len(self.gt.container_points_m):
                log.log_static(schema.GT_CONTAINER_SHAPE, self.gt.container_points_m)
            if np.isfinite(self.gt.jug_pose).all(axis=1).any():  # drawn at GT_JUG_POSE
                log.log_static(schema.GT_JUG_MESH, jug_mesh())
        elif rec.annotation is not None:
            log.log_static(schema.META_GROUND_TRUTH, _gt_record(rec))

    def frame(self, tr: FrameTrace, img1: Any, img2: Any) -> None:
        log, f = self.log, tr.index
        for v, view in enumerate(VIEWS):
            for data in self.packets[v].pop(f, []):
                log.log(schema.entity(schema.CAMERA_VIDEO, view=view), data, frame=f)
            log.log(schema.entity(schema.CONTAINER_BOX, view=view), tr.boxes_px[v], frame=f)
            poly = mask_polygon(tr.masks[v], tr.scale)
            if poly is not None:
                log.log(schema.entity(schema.CONTAINER_MASK, view=view), poly, frame=f)
            log.log(
                schema.entity(schema.FILLING_PROBS_VIEW, view=view), tr.filling_views[v], frame=f
            )
            for key, ent in (("container_masks", schema.GT_CONTAINER_MASK),
                             ("jug_masks", schema.GT_JUG_MASK)):  # fmt: skip
                packed = self.gt_packed.get(key)
                if packed is not None and f < len(packed):
                    m = np.unpackbits(packed[f, v], axis=-1, count=self.rec.width_px).astype(bool)
                    gp = mask_polygon(m)
                    if gp is not None:
                        log.log(schema.entity(ent, view=view), gp, frame=f)
        log.log(schema.FILLING_PROBS, tr.filling_fused, frame=f)
        label = schema.FILLING_CLASSES[int(np.argmax(tr.filling_fused))]
        log.log(schema.FILLING_DECISION, label, frame=f)
        for v in range(2):
            if tr.reinitialised[v]:
                log.event("phase", frame=f, level="debug", stage="tracking",
                          view=VIEWS[v], what="tracker_reinitialised")  # fmt: skip

    def finish(self, res: PerceptionResult) -> None:
        log, est = self.log, res.estimates
        ex = est.extra
        if hands_warning(est) is not None:
            log.event("hands_not_found", frame=0, level="warn",
                      source=ex.get("hands_source"), n_frames=est.n_frames,
                      frames_with_hands_per_view=ex.get("hands_found_frames"),
                      frames_with_3d_hands=ex.get("hands_3d_frames"))  # fmt: skip
        if container_warning(est) is not None:
            log.event("container_not_found", frame=0, level="warn", n_frames=est.n_frames,
                      frames_with_container_per_view=_found_per_view(est))
        start = int(ex.get("handover_start_frame", -1))
        if start >= 0:
            side = SIDES[int(ex["holding_hand"][start])]
            log.event("phase", frame=start, stage="perception", what="handover_start",
                      hand=side)  # fmt: skip
        for f in range(est.n_frames):
            for v, view in enumerate(VIEWS):
                for s, side in enumerate(SIDES):
                    log.log(schema.entity(schema.HAND_KEYPOINTS_2D, view=view, side=side),
                            res.keypoints_2d[f, v, s], frame=f)  # fmt: skip
            for s, side in enumerate(SIDES):
                log.log(schema.entity(schema.HAND_KEYPOINTS_RAW, side=side), est.hands_raw_m[f, s],
                        frame=f)  # fmt: skip
                log.log(schema.entity(schema.HAND_KEYPOINTS, side=side), est.hands_m[f, s], frame=f)
                log.log(schema.entity(schema.HAND_POSE, side=side), res.hand_poses[f, s], frame=f)
            log.log(schema.CONTAINER_CENTROID_RAW, est.centroid_raw_m[f][None], frame=f)
            log.log(schema.CONTAINER_CENTROID, est.centroid_m[f][None], frame=f)
            log.log(schema.CONTAINER_POSE, res.container_pose[f], frame=f)
            dims = res.lode.dimensions if f >= res.lode_frame >= 0 else np.full(5, np.nan)
            log.log(schema.CONTAINER_DIMENSIONS, dims, frame=f)
            mass = [est.container_mass_kg, est.filling_mass_kg, est.mass_kg]
            log.log(schema.MASS_ESTIMATE, np.array(mass, float), frame=f)
            if self.gt is not None and f < self.gt.n_frames:
                log.log(schema.GT_CONTAINER_POSE, self.gt.container_pose[f], frame=f)
                log.log(schema.GT_JUG_POSE, self.gt.jug_pose[f], frame=f)
                for s, side in enumerate(SIDES):
                    log.log(schema.entity(schema.GT_HAND_KEYPOINTS, side=side),
                            self.gt.hands_m[f, s], frame=f)  # fmt: skip
        if res.lode.ok:
            log.log(schema.CONTAINER_SHAPE, res.lode.points_m, frame=max(res.lode_frame, 0))
            verts, tris = profile_mesh(res.lode.profile_m)
            log.log_static(schema.CONTAINER_MESH, Mesh(vertices_m=verts, triangles=tris))
        log.event("phase", frame=max(est.n_frames - 1, 0), stage="perception", what="done",
                  filling=est.filling_class, volume_ml=_num(est.volume_ml),
                  width_max_m=_num(est.width_max_m), height_m=_num(est.height_m),
                  mass_kg=_num(est.mass_kg))  # fmt: skip


def hands_warning(est: Any) -> str | None:
    """One line when the run's hand source found no hand in 3D in any frame (ψ_h then has
    no hand to measure); None otherwise or when hands were not asked for."""
    ex = est.extra
    if ex.get("hands_source") in (None, "none") or ex.get("hands_3d_frames", 1) > 0:
        return None
    per_view = ex.get("hands_found_frames", [0, 0])
    return (f"{est.recording_id}: no hand found in 3D in any of {est.n_frames} frames "
            f"(hands source {ex.get('hands_source')}; frames with a hand per view: "
            f"{per_view[0]}, {per_view[1]}): the simulated person has no hands")  # fmt: skip


def _found_per_view(est: Any) -> list[int]:
    """Frames in which the tracker held the container, per view."""
    lost = est.extra.get("tracking_lost_frames", [est.n_frames, est.n_frames])
    return [int(est.n_frames - n) for n in lost]


def container_warning(est: Any) -> str | None:
    """One line when the container was located in 3D (a finite centroid) in no frame: the
    handover then cannot be simulated; None otherwise."""
    if np.isfinite(est.centroid_m).all(axis=1).any():
        return None
    a, b = _found_per_view(est)
    return (f"{est.recording_id}: no container located in 3D in any of {est.n_frames} frames "
            f"(frames with a container per view: {a}, {b}): there is nothing to hand over")


def _num(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def perceive_to_dir(
    recording: str | Path,
    out_dir: str | Path,
    config: PerceptionConfig | None = None,
    formats: tuple[str, ...] = ("rrd", "mcap"),
    stem: str = "perception",
    progress: bool = True,
    log: RunLog | None = None,
    live: LiveConfig | None = None,
) -> tuple[PerceptionResult, Path]:
    """Perceive one recording, save ``estimates.npz`` in ``out_dir`` and log every stage.

    With ``log`` given, logs into it (and leaves it open) instead of opening
    ``<out_dir>/<stem>.rrd/.mcap`` (streamed live too with ``live``). Returns (result,
    path of estimates.npz).
    """
    c = config or PerceptionConfig()
    check_config(c)  # bad options: one line before any work, no log opened
    rec = open_recording(recording)
    out = Path(out_dir)
    own = log is None
    if log is None:
        meta = {"source": "vision", "config": _config_dict(c), "stage": "perception"}
        log = RunLog(out, stem=stem, recording_id=rec.recording_id, metadata=meta,
                     seed=c.seed, formats=formats, live=live)  # fmt: skip
    try:
        logging = formats or not own or live is not None
        res = perceive_logged(rec, c, log if logging else None, progress)
    finally:
        if own:
            log.close()
    path = res.estimates.save(out / "estimates.npz")
    return res, path


def perceive_logged(
    recording: str | Path | Recording,
    config: PerceptionConfig | None = None,
    log: RunLog | None = None,
    progress: bool = True,
) -> PerceptionResult:
    """Perceive one recording, logging every stage into ``log`` when given (left open)."""
    c = config or PerceptionConfig()
    rec = recording if isinstance(recording, Recording) else open_recording(recording)
    for warning in rec.warnings:  # input problems the run goes on with: said and logged
        name, _, message = warning.partition(": ")
        if name != "views_differ_in_length":  # that one is said when the recording opens
            print(f"warning: {rec.recording_id}: {message}", file=sys.stderr)
        if log is not None:
            log.event(name, frame=0, level="warn", message=message)
    logger = _Logger(log, rec) if log is not None else None
    res = perceive(rec, c, on_frame=logger.frame if logger else None, progress=progress)
    if logger is not None:
        logger.finish(res)
    for line in (container_warning(res.estimates), hands_warning(res.estimates)):
        if line is not None:
            print(f"warning: {line}", file=sys.stderr)
    return res


def _config_dict(c: PerceptionConfig) -> dict[str, Any]:
    d = dataclasses.asdict(c)
    return {k: v for k, v in d.items() if v is not None}
