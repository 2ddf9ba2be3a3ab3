"""The perception runner: a stereo recording → :class:`replay.estimates.Estimates`.

Per frame pair: container tracking on the segmenter's pixels in both views
and per-view filling probabilities (the pixels helper's
:class:`perception.pixels.PixelStage`: segmenter, one
:class:`perception.tracking.ContainerTracker` per view, filling CNN), centroid triangulated from
the two tracked boxes' centres, 2D hand keypoints (OpenPose JSON next to the
recording, or the synthetic detector model on ground-truth projections),
filling probabilities per view (:class:`perception.filling.FillingClassifier`)
fused over views and time. LoDE runs on the tracked masks of the first frames
where both views see the container well, preferring frames where no hand
keypoint overlaps its box, and keeps the median (by width) of up to
``lode_runs`` estimates (``centroid_correction=True`` shifts the box-centre
centroids by LoDE's axis centre; off by default: with tracker masks LoDE
shares the boxes' bias and the shift made the centroid worse). After the
pass: 3D hands triangulated and Kalman-filtered, the centroid
Kalman-filtered, the container's orientation from the hand that holds it,
and the mass m̃ = m_C + λ̃ Ṽ ρ(τ̃) with m_C from the catalog.

``masks="gt"`` replaces the tracker's masks by the recording's ground-truth
masks (an oracle, for measuring the geometry alone); ``"tracker"`` is the
default and never reads ground truth at inference.

Every stage is logged through :mod:`perception.perceive_log` when a
:class:`replay.log.RunLog` is given.

>>> PerceptionConfig().lode_runs
5
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Callable, Generator, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from perception import lode as lode_mod
from perception.container_masks import ContainerMasker, MaskSettings
from perception.filling.fusion import recording_probs
from perception.hand_sources import keypoints_2d
from perception.hands import (
    filter_hands,
    hand_frames,
    hand_poses,
    handover_start_frame,
    holding_hand,
    quaternion_from_matrix,
    read_keypoints_3d,
    triangulate_hands,
)
from perception.kalman import filter_track
from perception.mediapipe_hands import HandDetectorConfig
from perception.recording import Recording, iter_frames
from perception.triangulation import triangulate
from replay.containers import CONTAINERS, DENSITY_G_PER_ML, parse_filling_class
from replay.errors import InputError
from replay.estimates import Estimates
from replay.schema import FILLING_CLASSES

FloatArray = NDArray[np.float64]
N_CLASSES = len(FILLING_CLASSES)


@dataclasses.dataclass(frozen=True)
class PerceptionConfig:
    """Parameters of one perception run."""

    masks: str = "tracker"  # "tracker" | "gt" (oracle masks from the ground truth)
    hands: str = "auto"  # "auto" | "openpose" | "mediapipe" | "synthetic" | "none"
    hand_detector: HandDetectorConfig = dataclasses.field(default_factory=HandDetectorConfig)
    hands_in_parallel: bool = True  # real detector in a worker thread beside the segmenter
    decode_ahead: int = 2  # frame pairs decoded ahead in a worker thread (0: in the loop)
    seed: int = 0
    lode_runs: int = 5  # LoDE estimates fused (median by width), hands clear of the container
    lode_max_runs: int = 12  # at most this many LoDE runs while looking for clear frames
    lode_every: int = 3  # frames between LoDE runs
    lode_min_score: float = 0.5
    lode_occlusion: bool = True  # hand pixels (from the 2D keypoints) cannot refute LoDE
    centroid_correction: bool = False  # shift box-centre centroids by LoDE's axis centre
    max_correction_m: float = 0.02
    fine_boxes: bool = True  # tracked boxes from the upsampled probability, not the 1/4 mask
    fine_container_only: bool = True  # ... of the container class (not container + jug)
    fine_threshold: float = 0.4  # of the full-resolution masks (chosen on a dev set, benchmarks)
    mask_refine: str | None = None  # LoDE's masks: one of perception.refine.REFINEMENTS;
    # None: by footage (perception.container_masks.footage_defaults: none on our renders)
    centroid_gate_px: float = 25.0  # reprojection gate of the box-centre triangulation
    holding_distance_m: float = 0.15  # a hand this close to the centroid holds it
    filling: bool = True
    filling_every: int = 1  # classify every N-th frame pair (fusion steps only on those)
    torch_threads: int = 1  # intra-op threads for the small CNNs (more only contend)
    max_frames: int | None = None
    segmentation_weights: str | None = None  # None: by footage (footage_defaults:
    # perception/models/segmentation.pt on our renders, segmentation_mixed2.pt on real footage)
    cues: str = "hands,stereo"  # appearance-independent cues (perception.cues): any of
    # hands, stereo (includes the table plane), table; "none" = the network alone
    filling_weights: str | None = None  # default: perception/models/filling.pt
    lode: lode_mod.LodeConfig = dataclasses.field(default_factory=lode_mod.LodeConfig)


def check_config(c: PerceptionConfig) -> None:
    """Refuse bad perception options before any work (and before a log is opened, so a
    refused run leaves an earlier run's logs alone): :class:`InputError`, one line naming
    the option. Counts must be at least 1, ``cues`` a known non-empty list (or 'none'),
    and named weights files must load."""
    from perception.pixels import parse_cues

    for flag, value in (("--max-frames", c.max_frames), ("--filling-every", c.filling_every)):
        if value is not None and value < 1:
            raise InputError(f"{flag} {value}: must be at least 1 (leave it out for the default)")
    if not c.cues.strip():
        raise InputError("--cues '': no cue named; give a comma-separated subset of hands, "
                         "stereo, table, or none")
    try:
        parse_cues(c.cues)
    except ValueError as exc:
        raise InputError(f"--cues {c.cues!r}: {exc}") from None
    for flag, path in (("--segmentation-weights", c.segmentation_weights),
                       ("--filling-weights", c.filling_weights)):
        if path is not None:
            try:
                stat = os.stat(path)
                key: tuple[int, int] = (stat.st_mtime_ns, stat.st_size)
            except OSError:
                key = (0, 0)  # the loader says what is wrong with it
            _weights_load(flag, str(path), key)


@functools.lru_cache(maxsize=8)
def _weights_load(flag: str, path: str, key: tuple[int, int]) -> None:
    """Load the weights file ``path`` named by ``flag`` once per version of it (``key``: its
    mtime and size; a batch or an evaluation checks the same file for every recording),
    its :class:`InputError` prefixed by the option. A failure is not cached."""
    if flag == "--segmentation-weights":
        from perception.segmentation import ContainerSegmenter as Model
    else:
        from perception.filling.model import FillingClassifier as Model  # type: ignore[assignment]
    try:
        Model.load(path)
    except InputError as exc:
        raise InputError(f"{flag} {exc}") from None


@dataclasses.dataclass
class FrameTrace:
    """What one frame pair produced (kept for logging and evaluation)."""

    index: int
    boxes_px: FloatArray  # (2, 4) NaN when lost
    masks: list[NDArray[np.bool_] | None]  # per view, at 1/scale
    scale: int
    lost: tuple[bool, bool]
    reinitialised: tuple[bool, bool]
    scores: tuple[float, float]
    filling_views: FloatArray  # (2, 8) NaN when no crop
    filling_fused: FloatArray  # (8,)


@dataclasses.dataclass
class PerceptionResult:
    """Estimates plus the per-frame intermediate products."""

    estimates: Estimates
    traces: list[FrameTrace]
    keypoints_2d: FloatArray  # (T, 2 views, 2 hands, 21, 3)
    lode: lode_mod.LodeResult
    lode_frame: int
    hand_poses: FloatArray  # (T, 2, 7)
    container_pose: FloatArray  # (T, 7)


def box_centre_px(box: FloatArray) -> FloatArray:
    """Centre (x, y) of an exclusive-max pixel box in pixel-centre coordinates."""
    b = np.asarray(box, dtype=np.float64)
    return np.array([(b[0] + b[2]) / 2 - 0.5, (b[1] + b[3]) / 2 - 0.5])


def scaled_projection(p: FloatArray, scale: int) -> FloatArray:
    """Projection onto a 1/scale image whose pixel i covers full-res pixels [s·i, s·i + s)."""
    s = np.array([[1 / scale, 0, 0.5 / scale - 0.5], [0, 1 / scale, 0.5 / scale - 0.5], [0, 0, 1]])
    return np.asarray(s @ p)


def hand_occluders(kp_frame: FloatArray, shape: tuple[int, int], scale: int
                   ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Per view, the pixels the hands cover (masks of ``shape`` at 1/``scale``) from one
    frame's 2D keypoints (2 views, 2 hands, 21, 3) in full-resolution px."""
    from perception.occlusion import hand_occlusion_mask

    kp = np.array(kp_frame, dtype=np.float64)
    kp[..., :2] /= scale
    return hand_occlusion_mask(kp[0], shape), hand_occlusion_mask(kp[1], shape)


def container_orientation(
    centroid_m: FloatArray, hands_m: FloatArray, holding_distance_m: float
) -> FloatArray:
    """Container orientation (T, 4) xyzw: identity until a hand holds it (palm centre within
    ``holding_distance_m``), then that hand's rotation relative to when it took hold."""
    t = len(centroid_m)
    out = np.tile([0.0, 0.0, 0.0, 1.0], (t, 1))
    frames = [hand_frames(hands_m[:, i], side) for i, side in enumerate(("left", "right"))]
    holder, ref = -1, np.eye(3)
    for f in range(t):
        dists = [np.linalg.norm(frames[i][0][f] - centroid_m[f]) for i in range(2)]
        ok = [np.isfinite(d) and d < holding_distance_m and np.isfinite(frames[i][1][f]).all()
              for i, d in enumerate(dists)]  # fmt: skip
        if holder < 0 or not ok[holder]:
            cands = [i for i in range(2) if ok[i]]
            if cands:
                holder = min(cands, key=lambda i: dists[i])
                ref = frames[holder][1][f]
            else:
                holder = -1
                continue
        rel = frames[holder][1][f] @ ref.T
        q = quaternion_from_matrix(rel)
        if np.isfinite(q).all():
            out[f] = q
    return out


def _filling_mass(probs: FloatArray, volume_ml: float) -> tuple[str, float]:
    """Decision and filling mass kg (unknown / empty → 0)."""
    label = FILLING_CLASSES[int(np.argmax(probs))]
    ftype, level = parse_filling_class(label)
    density = DENSITY_G_PER_ML.get(ftype, 0.0)
    vol = volume_ml if np.isfinite(volume_ml) else 0.0
    return label, level * vol * density / 1000.0


MIN_CROP_PX = 200.0
"""Boxes smaller than this (full-resolution px²) are not classified (as the pixels stage)."""


def _box_area(b: FloatArray) -> float:
    a = float((b[2] - b[0]) * (b[3] - b[1]))
    return a if np.isfinite(a) else 0.0


def hands_clear_of_box(kp: FloatArray, boxes: FloatArray, margin: float = 0.1) -> bool:
    """True when no detected hand keypoint (2 views, 2 hands, 21, 3) lies inside either view's
    box enlarged by ``margin`` of its size: the container is not occluded by a hand."""
    for v in range(2):
        b = boxes[v]
        dx, dy = margin * (b[2] - b[0]), margin * (b[3] - b[1])
        pts = kp[v, ..., :2].reshape(-1, 2)
        with np.errstate(invalid="ignore"):
            inside = ((pts[:, 0] > b[0] - dx) & (pts[:, 0] < b[2] + dx)
                      & (pts[:, 1] > b[1] - dy) & (pts[:, 1] < b[3] + dy))  # fmt: skip
        if inside.any():
            return False
    return True


def _lode_candidates(tr: FrameTrace, config: PerceptionConfig, shape: tuple[int, int]) -> bool:
    if any(tr.lost) or any(tr.reinitialised) or min(tr.scores) < config.lode_min_score:
        return False
    h, w = shape
    b = tr.boxes_px
    inside = (b[:, 0] > 2) & (b[:, 1] > 2) & (b[:, 2] < w - 2) & (b[:, 3] < h - 2)
    return bool(inside.all())


def perceive(
    rec: Recording,
    config: PerceptionConfig | None = None,
    on_frame: Callable[[FrameTrace, NDArray[np.uint8], NDArray[np.uint8]], None] | None = None,
    progress: bool = False,
) -> PerceptionResult:
    """Run perception over a recording. ``on_frame`` sees each trace with its two frames.

    Torch runs with ``config.torch_threads`` intra-op threads for the call (restored after).
    """

    c = config or PerceptionConfig()
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(c.torch_threads)  # small nets: extra threads only contend
    try:
        return _perceive(rec, c, on_frame, progress)
    finally:
        torch.set_num_threads(threads)


def _perceive(
    rec: Recording,
    c: PerceptionConfig,
    on_frame: Callable[[FrameTrace, NDArray[np.uint8], NDArray[np.uint8]], None] | None,
    progress: bool,
) -> PerceptionResult:
    n = rec.n_frames if c.max_frames is None else min(rec.n_frames, c.max_frames)
    kp2d, kp_source = keypoints_2d(rec, c.hands, c.seed, n)
    p1, p2 = (cal.projection for cal in rec.calibrations)
    stereo = None
    if kp_source == "mediapipe":
        from perception.mediapipe_hands import HandModels, StereoHands

        models = HandModels(threads=c.hand_detector.threads,
                            landmark_model=c.hand_detector.landmark_model)  # fmt: skip
        stereo = StereoHands(models, (p1, p2), c.hand_detector)
    classifier = _load_classifier(c.filling_weights) if c.filling else None
    masker = ContainerMasker(rec, MaskSettings.of(c))
    frames: Any = iter_frames(rec, stop=n)
    if c.decode_ahead > 0:
        frames = decoded_ahead(frames, c.decode_ahead)
    if progress:
        from tqdm import tqdm

        frames = tqdm(frames, total=n, desc=f"perceive {rec.recording_id}", unit="frame")
    pool = None
    if stereo is not None and c.hands_in_parallel:
        from concurrent.futures import ThreadPoolExecutor

        pool = ThreadPoolExecutor(1, thread_name_prefix="hands")
    try:
        result = _frame_loop(rec, c, kp2d, kp_source, stereo, pool, frames, (p1, p2),
                             classifier, masker, on_frame)  # fmt: skip
        chosen = masker.settings
        if chosen.masks == "tracker":
            result.estimates.extra.update(
                segmentation_weights=Path(str(chosen.segmentation_weights)).name,
                mask_refine=chosen.mask_refine)
        return result
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        close = getattr(frames, "close", None)
        if close is not None:
            close()


def decoded_ahead(frames: Iterator[Any], depth: int) -> Generator[Any, None, None]:
    """The items of ``frames`` (decoded frame pairs) in order, produced by a worker thread
    up to ``depth`` ahead of the consumer: decoding and colour conversion (PyAV, which
    releases the GIL) overlap the consumer's work. An exception of ``frames`` is raised
    in the consumer at its place in the sequence; closing the generator stops the worker."""
    import queue
    import threading

    q: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(item: tuple[str, Any]) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        try:
            for item in frames:
                if not put(("item", item)):
                    return
            put(("end", None))
        except BaseException as exc:  # handed to the consumer
            put(("error", exc))
        finally:
            close = getattr(frames, "close", None)
            if close is not None:
                close()

    worker = threading.Thread(target=work, name="decode", daemon=True)
    worker.start()
    try:
        while True:
            kind, value = q.get()
            if kind == "end":
                return
            if kind == "error":
                raise value
            yield value
    finally:
        stop.set()
        worker.join()


def _frame_loop(
    rec: Recording, c: PerceptionConfig, kp2d: FloatArray, kp_source: str, stereo: Any,
    pool: Any, frames: Any, projs: tuple[FloatArray, FloatArray], classifier: Any,
    masker: ContainerMasker,
    on_frame: Callable[[FrameTrace, NDArray[np.uint8], NDArray[np.uint8]], None] | None,
) -> PerceptionResult:  # fmt: skip
    """The per-frame pass. With a real detector in ``pool`` (its models release the GIL),
    frame f's hands are found while the segmenter works on frame f and while frame f − 1's
    LoDE run and logging finish; the container tracker, which uses hands only to score
    where a container may start, gets frame f − 1's hands (deterministic either way: each
    stage runs in frame order, on the same inputs)."""
    from perception.filling.fusion import INITIAL, fuse

    p1, p2 = projs
    traces: list[FrameTrace] = []
    shape = (rec.height_px, rec.width_px)
    lode_runs: list[tuple[int, lode_mod.LodeResult, FloatArray, bool]] = []
    prev = INITIAL.copy()

    def finish_frame(tr: FrameTrace, img1: NDArray[np.uint8], img2: NDArray[np.uint8]) -> None:
        """LoDE (when due) and logging of a frame whose hands are known (before the
        masker moves on to the next frame: LoDE reads its segmentation)."""
        f, boxes, masks = tr.index, tr.boxes_px, tr.masks
        due = not lode_runs or f - lode_runs[-1][0] >= c.lode_every
        n_clear = sum(r[3] for r in lode_runs)
        more = n_clear < c.lode_runs and len(lode_runs) < c.lode_max_runs
        if more and due and _lode_candidates(tr, c, shape):
            clear = hands_clear_of_box(kp2d[f], boxes)
            cen = triangulate(p1, p2, box_centre_px(boxes[0]), box_centre_px(boxes[1]))
            (m1, m2), s = masker.fine_masks(masks, tr.scale, shape, (img1, img2), kp2d[f],
                                            tr.filling_views[:, FILLING_CLASSES.index("unknown")])
            if m1 is not None and m2 is not None:
                occ = hand_occluders(kp2d[f], m1.shape, s) if c.lode_occlusion else None
                res = lode_mod.estimate(
                    m1, m2, scaled_projection(p1, s), scaled_projection(p2, s), cen, c.lode, occ
                )
                if res.ok:
                    lode_runs.append((f, res, cen, clear))
        if on_frame is not None:
            on_frame(tr, img1, img2)

    pending: tuple[FrameTrace, NDArray[np.uint8], NDArray[np.uint8]] | None = None
    for f, img1, img2 in frames:
        hands_kp = kp2d[f]
        if stereo is not None:
            if pool is not None:
                job = pool.submit(stereo.step, img1, img2)
                hands_kp = kp2d[f - 1] if f > 0 else kp2d[f]
            else:
                kp2d[f] = hands_kp = stereo.step(img1, img2)
        if pending is not None:
            finish_frame(*pending)  # frame f - 1, while frame f's hands are being found
            pending = None
        boxes, masks, lost, reinit, scores, scale = masker.step(f, (img1, img2), hands_kp)
        views = np.full((2, N_CLASSES), np.nan)
        if f % c.filling_every == 0:
            have = [v for v in range(2) if not lost[v] and _box_area(boxes[v]) >= MIN_CROP_PX]
            if classifier is not None and have:
                from perception.filling.model import square_crop

                imgs = (img1, img2)
                views[have] = classifier.predict([square_crop(imgs[v], boxes[v]) for v in have])
            prev = fuse(prev, views[0], views[1])
        if stereo is not None and pool is not None:
            kp2d[f] = job.result()
        tr = FrameTrace(f, boxes, masks, scale, lost, reinit, scores, views, prev.copy())
        traces.append(tr)
        pending = (tr, img1, img2)
    if pending is not None:
        finish_frame(*pending)
    result = _finish(rec, c, traces, kp2d, kp_source, lode_runs, (p1, p2),
                     classifier is not None)  # fmt: skip
    if stereo is not None:
        result.estimates.extra["hand_detector"] = stereo.counts()
    return result


def _load_classifier(path: str | None) -> Any:
    """The filling classifier; None when the default weights are absent (probabilities
    then stay at the prior). Named weights must load."""
    from perception.filling.model import FillingClassifier

    if path is not None:
        return FillingClassifier.load(path)
    try:
        return FillingClassifier.load_default()
    except InputError:
        return None


def _finish(
    rec: Recording,
    c: PerceptionConfig,
    traces: list[FrameTrace],
    kp2d: FloatArray,
    kp_source: str,
    lode_runs: list[tuple[int, lode_mod.LodeResult, FloatArray, bool]],
    projs: tuple[FloatArray, FloatArray],
    have_classifier: bool,
) -> PerceptionResult:
    p1, p2 = projs
    n = len(traces)
    kp2d = kp2d[:n]
    boxes = np.stack([t.boxes_px for t in traces]) if traces else np.zeros((0, 2, 4))
    uv = np.stack([[box_centre_px(b) for b in fb] for fb in boxes]) if n else np.zeros((0, 2, 2))
    raw = (
        triangulate(p1, p2, uv[:, 0], uv[:, 1], gate_px=c.centroid_gate_px)
        if n
        else np.zeros((0, 3))
    )
    # prefer runs where no hand overlapped the container (occlusion only shrinks the hull)
    pool = [r for r in lode_runs if r[3]] or lode_runs
    if pool:
        order = sorted(range(len(pool)), key=lambda i: pool[i][1].width_max_m)
        lode_frame, best, cen_at, _ = pool[order[len(order) // 2]]
    else:
        lode_frame, best, cen_at = -1, lode_mod.failed(np.full(3, np.nan)), np.full(3, np.nan)
    offset = best.center_m - cen_at if (best.ok and c.centroid_correction) else np.zeros(3)
    if not np.isfinite(offset).all() or np.linalg.norm(offset) > c.max_correction_m:
        offset = np.zeros(3)  # a large shift means LoDE saw a different extent: do not trust
    centroid = filter_track((raw + offset)[:, None, :])[:, 0] if n else np.zeros((0, 3))
    # 3D hands
    if kp_source == "openpose" and rec.keypoint_dirs[0] is not None:
        kp3d_dir = rec.keypoint_dirs[0].parent / (rec.keypoint_dirs[0].name + "_3d")
        hands_raw = (
            read_keypoints_3d(kp3d_dir, n)
            if kp3d_dir.is_dir()
            else triangulate_hands(kp2d[:, 0], kp2d[:, 1], p1, p2)
        )
    else:
        hands_raw = triangulate_hands(kp2d[:, 0], kp2d[:, 1], p1, p2)
    hands = filter_hands(hands_raw) if n else hands_raw
    orientation = container_orientation(centroid, hands, c.holding_distance_m)
    holder = holding_hand(centroid, hands, c.holding_distance_m) if n else np.zeros(0, int)
    seen_2d: NDArray[np.bool_] = (np.asarray(np.isfinite(kp2d[..., 0]).any(axis=(2, 3))) if n
                                  else np.zeros((0, 2), bool))  # fmt: skip
    fused = np.stack([t.filling_fused for t in traces]) if n else np.zeros((0, N_CLASSES))
    # One decision per recording: the fused status averaged over the end of the recording
    # (the per-frame status reacts within frames; the content is settled once pouring ends).
    final = recording_probs(fused) if n else np.full(N_CLASSES, 1.0 / N_CLASSES)
    label, filling_kg = _filling_mass(final, best.volume_ml)
    spec = CONTAINERS.get(rec.container_id or "")
    m_c = spec.mass_kg if spec is not None else float("nan")
    total = (m_c if np.isfinite(m_c) else 0.0) + filling_kg
    est = Estimates(
        recording_id=rec.recording_id,
        source="vision",
        centroid_m=centroid,
        centroid_raw_m=raw,
        orientation_xyzw=orientation,
        hands_m=hands,
        hands_raw_m=hands_raw,
        boxes_px=boxes,
        filling_probs=fused,
        shape_points_m=best.points_m,
        width_profile_m=best.profile_m,
        width_top_m=best.width_top_m,
        width_bottom_m=best.width_bottom_m,
        width_max_m=best.width_max_m,
        height_m=best.height_m,
        volume_ml=best.volume_ml,
        filling_class=label,
        container_mass_kg=m_c,
        filling_mass_kg=filling_kg,
        mass_kg=total,
        frame_rate_hz=rec.frame_rate_hz,
        extra={
            "masks": c.masks,
            "hands_source": kp_source,
            "hands_found_frames": [int(seen_2d[:, v].sum()) for v in range(2)],
            "hands_3d_frames": int(np.isfinite(hands_raw[..., 0]).any(axis=(1, 2)).sum()),
            "holding_hand": holder.tolist(),
            "handover_start_frame": handover_start_frame(centroid, holder) if n else -1,
            "lode_frame": lode_frame,
            "lode_runs": len(lode_runs),
            "lode_clear_runs": int(sum(r[3] for r in lode_runs)),
            "filling_classifier": have_classifier,
            "container_mass_source": "catalog" if spec is not None else "unknown",
            "tracking_lost_frames": [int(sum(t.lost[v] for t in traces)) for v in range(2)],
            "tracking_reinitialisations": [
                int(sum(t.reinitialised[v] for t in traces)) for v in range(2)
            ],
        },
    )
    poses = hand_poses(hands) if n else np.zeros((0, 2, 7))
    pose = np.concatenate([centroid, orientation], axis=1) if n else np.zeros((0, 7))
    return PerceptionResult(est, traces, kp2d, best, lode_frame, poses, pose)
