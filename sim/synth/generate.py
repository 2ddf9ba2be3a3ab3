"""Generate synthetic recordings: one recording, a batch (parallel, resumable), the samples.

>>> spec = RecordingSpec("C1", 1, "water", 0.9)
>>> spec.recording_id, spec.stem
('C1/s0_fi3_fu2_b0_l0', 's0_fi3_fu2_b0_l0')
>>> a, b = (recording_seed(0, spec.recording_id).generate_state(2) for _ in range(2))
>>> bool((a == b).all())
True
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from replay.container_shape import container_shape, surface_points, width_profile_m
from replay.containers import (
    CONTAINERS,
    DENSITY_G_PER_ML,
    FEASIBLE_FILLINGS,
    FILLING_LEVELS,
    FILLING_TYPES,
    CcmName,
    filling_mass_kg,
    total_mass_kg,
)
from replay.dataset import GroundTruth, RecordingPaths, write_annotations
from replay.schema import FRAME_RATE_HZ
from sim.synth.motion import Motion, ScriptParams, build_motion, sample_params

REGION_CASES = ("clear_region", "disjoint_regions", "no_region")
PHASE_NAMES = (
    "jug_reach", "jug_lift", "pour_start", "pour_end", "jug_back", "jug_released",
    "container_reach", "grip_closed", "handover_start", "handover_end",
)  # fmt: skip
"""Names of ``ScriptParams.timing`` (see :func:`sim.synth.motion.default_timing`)."""
CROSSING_OCCLUSION = 0.25  # jug hides >= 25 % of the container's points in one view
DEFAULT_SIZE = (640, 360)
DEFAULT_FRAMES = 8 * FRAME_RATE_HZ  # 8 s per recording


@dataclasses.dataclass(frozen=True)
class RecordingSpec:
    """What to generate: container, scenario (1 ↔ s0, 2 ↔ s1), filling, level, and optional
    requested case (``clear_region``/``disjoint_regions``/``no_region``/``jug_crossing``;
    None = drawn from the seed), background and lighting variants (CCM b, l)."""

    container_id: str
    scenario: int
    filling: str
    level: float
    case: str | None = None
    background: int = 0
    lighting: int = 0
    container_hand: str | None = None

    @property
    def ccm_name(self) -> CcmName:
        """CCM name fields."""
        return CcmName(
            self.scenario - 1,
            FILLING_TYPES.index(self.filling),
            FILLING_LEVELS.index(self.level),
            self.background,
            self.lighting,
        )

    @property
    def stem(self) -> str:
        """``sS_fiF_fuU_bB_lL``."""
        return self.ccm_name.stem

    @property
    def recording_id(self) -> str:
        """``C1/s0_fi3_fu2_b0_l0``."""
        return f"{self.container_id}/{self.stem}"


def recording_seed(master_seed: int, recording_id: str) -> np.random.SeedSequence:
    """The seed of one recording, derived from the master seed and the recording id only."""
    return np.random.SeedSequence([int(master_seed), zlib.crc32(recording_id.encode())])


def scene_variant(
    master_seed: int, container_id: str, scenario: int, filling: str, level: float
) -> tuple[int, int]:
    """Background and lighting variants (CCM b, l in {0, 1}) of a recording, from the seed."""
    key = f"{container_id}/{scenario}/{filling}/{level}".encode()
    rng = np.random.default_rng(np.random.SeedSequence([int(master_seed), zlib.crc32(key), 1]))
    b, lighting = rng.integers(0, 2, 2)
    return int(b), int(lighting)


def make_specs(
    containers: Sequence[str] = tuple(CONTAINERS),
    fillings: Sequence[tuple[str, float]] = FEASIBLE_FILLINGS,
    scenarios: Sequence[int] = (1, 2),
    master_seed: int = 0,
    case: str | None = None,
) -> list[RecordingSpec]:
    """Specs for containers × fillings × scenarios (the paper's 112 by default), with
    background/lighting variants drawn from the master seed."""
    out = []
    for c in containers:
        for f, lv in fillings:
            for s in scenarios:
                b, lighting = scene_variant(master_seed, c, s, f, lv)
                out.append(RecordingSpec(c, s, f, lv, case=case, background=b, lighting=lighting))
    return out


# --------------------------------------------------------------------------- cases
def region_parts(motion: Motion, frame: int | None = None) -> int:
    """Number of disjoint safe-grasp-region parts (0, 1, 2) at the hand-over start, from GT."""
    from sim.safe_region import safe_grasp_region

    p = motion.params
    shape = container_shape(p.container_id)
    f = motion.handover_start_frame if frame is None else frame
    f = min(max(f, 0), motion.n_frames - 1)
    region = safe_grasp_region(
        motion.container_pose[f, :3], surface_points(shape, 30, 24),
        [motion.hands_m[f, 0], motion.hands_m[f, 1]], shape.width_max_m,
    )  # fmt: skip
    return int(region.n_parts)


def region_case(n_parts: int) -> str:
    """Case name of a number of region parts."""
    return {0: "no_region", 1: "clear_region"}.get(n_parts, "disjoint_regions")


def choose_params(
    spec: RecordingSpec, n_frames: int, rng: np.random.Generator
) -> tuple[ScriptParams, Motion]:
    """Draw the script for ``spec``; when a region case is wanted, search grip heights and
    hand spreads (deterministically, from ``rng``) until the ground truth shows it."""
    wanted = spec.case
    crossing = None
    if wanted == "jug_crossing":
        crossing, wanted = True, None
    elif wanted in REGION_CASES:
        crossing = False
    if wanted is None:
        h = container_shape(spec.container_id).height_m
        options = ["clear_region", "no_region"] + (["disjoint_regions"] if h > 0.13 else [])
        wanted = str(rng.choice(options))
    base = sample_params(
        spec.container_id, spec.scenario, spec.filling, spec.level, n_frames, rng,
        jug_crossing=crossing, container_hand=spec.container_hand,
    )  # fmt: skip
    if spec.filling == "none":
        base = dataclasses.replace(base, jug_crossing=False)
    grips = rng.permutation(np.linspace(0.12, 0.88, 20))
    spreads = (base.grip_spread, 0.7, 1.2, 1.5)
    best: tuple[ScriptParams, Motion] | None = None
    for spread in spreads:
        for g in grips:
            params = dataclasses.replace(base, grip_frac=float(g), grip_spread=float(spread))
            motion = build_motion(params)
            if best is None:
                best = (params, motion)
            if region_case(region_parts(motion)) == wanted:
                return params, motion
    assert best is not None
    return best


# --------------------------------------------------------------------------- one recording
def generate_recording(
    root: Path,
    spec: RecordingSpec,
    size: tuple[int, int] = DEFAULT_SIZE,
    n_frames: int = DEFAULT_FRAMES,
    master_seed: int = 0,
    gt_logs: bool = False,
    codec: str = "h264",
) -> dict[str, Any]:
    """Render and write one recording under ``root`` (videos in ``codec``, ``h264`` or
    ``av1``); returns its annotation row."""
    import pybullet as p

    from sim.synth.cameras import ccm_views
    from sim.synth.render import render_background, render_view
    from sim.synth.scene import build_render_scene, pose_scene
    from sim.synth.writer import VideoWriter, write_calibrations, write_sidecar

    root = Path(root)
    rec = RecordingPaths(root, spec.container_id, spec.stem)
    rng = np.random.default_rng(recording_seed(master_seed, spec.recording_id))
    params, motion = choose_params(spec, n_frames, rng)
    shape = container_shape(spec.container_id)
    width, height = size
    cams = ccm_views(width, height, jitter_m=rng.uniform(-0.02, 0.02, (2, 3)))
    points = surface_points(shape)
    n = motion.n_frames
    hands_px = np.zeros((n, 2, 2, 21, 2))
    hands_vis = np.zeros((n, 2, 2, 21), bool)
    cmasks = np.zeros((n, 2, height, width), bool)
    jmasks = np.zeros((n, 2, height, width), bool)
    occlusion = np.zeros((n, 2))
    client = p.connect(p.DIRECT)
    static_client = p.connect(p.DIRECT)
    writers: list[VideoWriter] = []
    try:
        bodies = build_render_scene(
            client, shape, motion, spec.background, rng, static_client=static_client
        )
        backgrounds = [render_background(bodies, cam, spec.lighting) for cam in cams]
        writers = [VideoWriter(rec.video(v), width, height, codec) for v in (1, 2)]
        for f in range(n):
            pose_scene(bodies, motion, f)
            world_pts = points + motion.container_pose[f, :3]
            for v, cam in enumerate(cams):
                out = render_view(bodies, cam, spec.lighting, motion.hands_m[f], world_pts,
                                  backgrounds[v])  # fmt: skip
                writers[v].write(out.rgb)
                hands_px[f, v] = out.hands_px
                hands_vis[f, v] = out.hands_visible
                cmasks[f, v] = out.container_mask
                jmasks[f, v] = out.jug_mask
                occlusion[f, v] = out.jug_occlusion
        for w in writers:
            w.close()
        writers = []
    finally:
        for w in writers:
            w.abort()
        p.disconnect(client)
        p.disconnect(static_client)
    write_calibrations(rec, cams)
    gt = GroundTruth(
        container_pose=motion.container_pose,
        jug_pose=motion.jug_pose,
        hands_m=motion.hands_m,
        hands_px=np.nan_to_num(hands_px, nan=-1.0),
        hands_visible=hands_vis,
        container_masks=cmasks,
        jug_masks=jmasks,
        container_points_m=points,
        width_profile_m=width_profile_m(shape),
    )
    gt.save(rec.ground_truth)
    n_parts = region_parts(motion)
    crossing = bool(occlusion.max() >= CROSSING_OCCLUSION)
    case = "jug_crossing" if crossing else region_case(n_parts)
    row = annotation_row(spec, motion, size, case)
    if gt_logs:
        from sim.synth.gt_log import write_gt_log

        write_gt_log(rec, gt, cams, row, codec)
    write_sidecar(rec, {
        "annotation": row,
        "region_case": region_case(n_parts),
        "region_parts": n_parts,
        "jug_occlusion_max": [float(v) for v in occlusion.max(axis=0)],
        "jug_crossing_view": motion.crossing_view,
        "params": _jsonable(dataclasses.asdict(params)),
        # what the filling classifier sees: the level rises from 0 during the pour
        "filling_level_per_frame": [round(float(v), 4) for v in motion.level],
        "phase_frames": {
            name: round(v * (n - 1), 1)
            for name, v in zip(PHASE_NAMES, params.timing, strict=True)
        },
        "capacity_ml_shape": shape.capacity_ml,
        "master_seed": int(master_seed),
        "codec": codec,
        "format": "handover.synth/1",
    })  # fmt: skip
    return row


def annotation_row(
    spec: RecordingSpec, motion: Motion, size: tuple[int, int], case: str
) -> dict[str, Any]:
    """The ``annotations.csv`` row (``replay.dataset.ANNOTATION_FIELDS``) of a recording."""
    c = CONTAINERS[spec.container_id]
    return {
        "recording_id": spec.recording_id,
        "container_id": spec.container_id,
        "scenario": spec.scenario,
        "sequence": spec.stem,
        "width_top_m": c.width_top_m,
        "width_bottom_m": c.width_bottom_m,
        "height_m": c.height_m,
        "capacity_ml": c.capacity_ml,
        "container_mass_kg": c.mass_kg,
        "filling_type": spec.filling,
        "filling_level": spec.level,
        "filling_density_g_per_ml": DENSITY_G_PER_ML.get(spec.filling, 0.0),
        "filling_mass_kg": round(filling_mass_kg(spec.filling, spec.level, c.capacity_ml), 6),
        "mass_kg": round(total_mass_kg(c, spec.filling, spec.level), 6),
        "handover_start_frame": motion.handover_start_frame,
        "handover_hand": motion.params.container_hand,
        "n_frames": motion.n_frames,
        "width_px": size[0],
        "height_px": size[1],
        "case": case,
    }


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


# --------------------------------------------------------------------------- batches
def _worker(
    args: tuple[str, RecordingSpec, tuple[int, int], int, int, bool, str],
) -> dict[str, Any]:
    root, spec, size, n_frames, seed, gt_logs, codec = args
    return generate_recording(Path(root), spec, size, n_frames, seed, gt_logs, codec)


def generate_batch(
    root: Path,
    specs: Iterable[RecordingSpec],
    size: tuple[int, int] = DEFAULT_SIZE,
    n_frames: int = DEFAULT_FRAMES,
    master_seed: int = 0,
    workers: int = 1,
    gt_logs: bool = False,
    progress: bool = True,
    codec: str = "h264",
) -> list[dict[str, Any]]:
    """Generate every spec not already complete under ``root`` (resumable), with ``workers``
    processes and a progress bar; rewrites ``annotations.csv/.json`` with every complete
    recording of the root. Returns the rows of the requested specs."""
    from tqdm import tqdm

    from sim.synth.writer import is_complete, read_sidecar

    root = Path(root)
    specs = list(specs)
    todo = [s for s in specs
            if not _complete_for(root, s, size, n_frames, master_seed, gt_logs, codec)]
    jobs = [(str(root), s, size, n_frames, master_seed, gt_logs, codec) for s in todo]
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc="synth", unit="rec",
               disable=not progress)  # fmt: skip
    try:
        if workers <= 1 or len(jobs) <= 1:
            for job in jobs:
                _worker(job)
                bar.update()
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                futures = [pool.submit(_worker, job) for job in jobs]
                for fut in as_completed(futures):
                    fut.result()
                    bar.update()
    finally:
        bar.close()
    rows = []
    wanted = {s.recording_id for s in specs}
    out = []
    for rec in sorted(root.glob("*/gt/*.json")):
        paths = RecordingPaths(root, rec.parent.parent.name, rec.stem)
        doc = read_sidecar(paths)
        if doc and is_complete(paths):
            rows.append(doc["annotation"])
            if paths.recording_id in wanted:
                out.append(doc["annotation"])
    write_annotations(root, rows)
    return out


def _complete_for(
    root: Path,
    spec: RecordingSpec,
    size: tuple[int, int],
    n_frames: int,
    seed: int,
    gt_logs: bool = False,
    codec: str = "h264",
) -> bool:
    """Complete *and* made with the same size, length, seed and codec (else regenerate)."""
    from sim.synth.writer import is_complete, read_sidecar

    rec = RecordingPaths(root, spec.container_id, spec.stem)
    if not is_complete(rec):
        return False
    logs = [rec.ground_truth.with_suffix(s) for s in (".rrd", ".mcap")]
    if gt_logs and not all(f.is_file() for f in logs):
        return False
    doc = read_sidecar(rec) or {}
    row = doc.get("annotation", {})
    return bool(
        row.get("width_px") == size[0] and row.get("height_px") == size[1]
        and row.get("n_frames") == n_frames and doc.get("master_seed") == seed
        and doc.get("codec", "av1") == codec
    )  # fmt: skip
