"""Realistic handover episodes logged with RunLog, with failures injected on request.

Geometry (world = board frame, z up, metres): the container starts on the table
at (0, 0.10, 0.70), the right hand picks it up at frame 30 and brings it to
(0, 0.35, 0.95) by frame 60; the left hand holds the jug at (0.25, 0.10, 0.85).
The recording has 90 frames (30 Hz); the simulation runs 1200 physics steps
(240 Hz, 5 s): grasp at step 560, person's hold released at 664, delivery
from 760, robot release at 1104. Scores are computed live with
:func:`replay.episode_scores.scores_from_measurements` from the logged values,
exactly like the simulator does.
"""

from __future__ import annotations

import dataclasses
import io
import math
from pathlib import Path

import numpy as np

from replay import schema
from replay.calibration import from_world_from_camera
from replay.episode_scores import Measurements, scores_from_measurements
from replay.log import RunLog
from replay.schema import Event
from replay.scoring import ScoreParameters

N_FRAMES = 90
N_STEPS = 1200
GRASP_STEP, RELEASE_CONSTRAINT_STEP, DELIVER_STEP, RELEASE_STEP = 560, 664, 760, 1104
LOG_EVERY = 8  # sim entities logged once per frame


@dataclasses.dataclass(frozen=True)
class Faults:
    """Which failures to inject."""

    target_switch: bool = False
    switch_contact: bool = False
    wrong_object: bool = False  # tracked mask/centroid follows the jug, frames 40-55
    hand_missing: bool = False  # right hand NaN frames 40-50
    hand_bone: bool = False  # right middle finger 3x too long, frames 30-34
    hand_jump: bool = False  # right hand offset 0.2 m at frame 25
    hands_swapped: bool = False  # left/right exchanged frames 50-60
    no_region: bool = False  # no safe region from frame 20: robot held back (NE)
    arm_stuck: bool = False  # the arm cannot follow its approach path from frame 30 (NE)
    slip: bool = False  # container contact lost for 40 steps while held
    drop: bool = False  # container contact lost until the release
    tip_over: bool = False
    miss: bool = False
    mismatch: bool = False  # simulated container left behind on the table, 0.3 m aside
    gt: bool = True  # log ground truth (masks, hands)
    images: bool = False  # log camera calibrations and small JPEG frames


def hand_template() -> np.ndarray:
    """21 keypoints of an open right hand at the origin (OpenPose layout), metres."""
    kp = np.zeros((21, 3))
    bases = [(-0.035, 0.0, 0.03), (-0.02, 0.0, 0.085), (0.0, 0.0, 0.09), (0.018, 0.0, 0.085),
             (0.034, 0.0, 0.075)]
    segs = [(0.03, 0.03, 0.025), (0.035, 0.025, 0.02), (0.04, 0.028, 0.022),
            (0.037, 0.026, 0.02), (0.03, 0.02, 0.018)]
    for f in range(5):
        base = np.array(bases[f])
        kp[1 + 4 * f] = base
        direction = base / np.linalg.norm(base)
        point = base.copy()
        for s in range(3):
            point = point + direction * segs[f][s]
            kp[2 + 4 * f + s] = point
    return kp


def container_position(frame: int) -> np.ndarray:
    """True container centroid at ``frame`` (held still after the recording ends)."""
    u = np.clip((min(frame, N_FRAMES - 1) - 30) / 30.0, 0.0, 1.0)
    return np.array([0.0, 0.10 + 0.25 * u, 0.70 + 0.25 * u])


JUG = np.array([0.25, 0.10, 0.85])


def _poly(center_px: np.ndarray, half: tuple[float, float]) -> np.ndarray:
    cx, cy = center_px
    w, h = half
    return np.array([[cx - w, cy - h], [cx + w, cy - h], [cx + w, cy + h], [cx - w, cy + h],
                     [cx - 0.8 * w, cy + 1.1 * h]])


def _px(p: np.ndarray, view: str) -> np.ndarray:
    sign = -1.0 if view == "view1" else 1.0
    return np.array([640 + 900 * (p[0] + sign * 0.05), 360 - 900 * (p[2] - 0.8)])


def _jpeg(view: str, frame: int, box: np.ndarray) -> bytes:
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (1280, 720), (90, 110, 130) if view == "view1" else (130, 110, 90))
    d = ImageDraw.Draw(img)
    d.rectangle([0, 480, 1280, 720], fill=(150, 120, 80))
    x0, y0, x1, y1 = box.tolist()
    d.rectangle([x0, y0, x1, y1], fill=(200, 30, 30))
    d.text((5, 5), f"{view} frame {frame}", fill=(255, 255, 255))
    out = io.BytesIO()
    img.save(out, format="JPEG", quality=80)
    return out.getvalue()


def log_recording_video(log: RunLog, root: Path) -> str:
    """Log a recording's two camera calibrations and its encoded videos (both views, each
    access unit at its frame), as perception does; returns the codec (``h264``/``av1``)."""
    import av

    from replay.calibration import load_calibration
    from replay.dataset import resolve_recording
    from replay.video_packets import iter_packets

    rec = resolve_recording(root)
    codec = ""
    for v, view in enumerate(schema.VIEWS, start=1):
        with av.open(str(rec.video(v))) as box:
            name = box.streams.video[0].codec_context.name
            w, h = box.streams.video[0].width, box.streams.video[0].height
        codec = "h264" if name == "h264" else "av1"
        cal = dataclasses.replace(load_calibration(rec.calibration(v)), width_px=w, height_px=h)
        log.log_static(schema.entity(schema.CAMERA, view=view), cal)
        video = schema.entity(schema.CAMERA_VIDEO, view=view)
        log.log_static(video, codec)
        for frame, data, _key in iter_packets(rec.video(v)):
            log.log(video, data, frame=frame)
    return codec


def write_case(out_dir: Path, name: str, faults: Faults | None = None,
               formats: tuple[str, ...] = ("rrd", "mcap"), seed: int = 0,
               video_of: Path | None = None) -> dict[str, Path]:
    """Write one episode; returns ``{format: path}``. ``video_of`` (a recording): log its
    calibrations and encoded camera videos instead of the small JPEG frames."""
    fl = faults or Faults()
    rng = np.random.default_rng(seed)
    template = hand_template()
    params = ScoreParameters()
    meta = {"source": "synthetic-test", "parameters": {"eta_m": params.eta_m,
                                                      "phi_rad": params.phi_rad}}
    with RunLog(out_dir, stem=name, recording_id="C1/s0_fi3_fu2_b0_l0", metadata=meta,
                seed=seed, formats=formats) as log:
        if video_of is not None:
            log_recording_video(log, video_of)
        elif fl.images:
            for view, x in zip(schema.VIEWS, (-0.6, 0.6), strict=True):
                t = np.eye(4)
                t[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
                t[:3, 3] = [x, -1.0, 0.9]
                log.log_static(schema.entity(schema.CAMERA, view=view), from_world_from_camera(
                    np.array([[900.0, 0, 640], [0, 900.0, 360], [0, 0, 1]]), t, 1280, 720))
        est_mass, true_mass = 0.35, 0.38
        log.log_static(schema.MASSES, np.array([est_mass, true_mass]))
        if fl.gt:
            log.log_static(schema.META_GROUND_TRUTH, {"container_id": "C1", "mass_kg": true_mass,
                                                      "handover_hand": "right"})
        hands_by_frame: dict[int, dict[str, np.ndarray]] = {}
        for f in range(N_FRAMES):
            c = container_position(f)
            right = template + c + np.array([-0.02, -0.045, -0.03])
            lowered = -0.1 * float(np.clip((f - 30) / 15, 0, 1))  # jug put down after pouring
            left = template * [-1, 1, 1] + JUG + np.array([0.0, -0.04, -0.05 + lowered])
            gt_hands = {"left": left.copy(), "right": right.copy()}
            right = right + rng.normal(0, 0.002, right.shape)
            left = left + rng.normal(0, 0.002, left.shape)
            if fl.hand_bone and 30 <= f <= 34:
                right[10:13] = right[9] + (right[10:13] - right[9]) * 6.0
            if fl.hand_jump and f == 25:
                right = right + np.array([0.2, 0.0, 0.0])
            if fl.hand_missing and 40 <= f <= 50:
                right[:] = np.nan
            if fl.hands_swapped and 50 <= f <= 60:
                left, right = right, left
            hands = {"left": left, "right": right}
            hands_by_frame[f] = hands
            tracked = JUG if fl.wrong_object and 40 <= f <= 55 else c
            for side in schema.SIDES:
                log.log(schema.entity(schema.HAND_KEYPOINTS, side=side), hands[side], frame=f)
                log.log(schema.entity(schema.HAND_KEYPOINTS_RAW, side=side), hands[side], frame=f)
                if fl.gt:
                    log.log(schema.entity(schema.GT_HAND_KEYPOINTS, side=side), gt_hands[side],
                            frame=f)
            log.log(schema.CONTAINER_CENTROID, (tracked + rng.normal(0, 0.001, 3))[None], frame=f)
            log.log(schema.CONTAINER_CENTROID_RAW, (tracked + rng.normal(0, 0.003, 3))[None],
                    frame=f)
            for view in schema.VIEWS:
                half = (25.0, 90.0) if tracked is JUG else (40.0, 50.0)
                poly = _poly(_px(tracked, view), half) + rng.normal(0, 0.5, (5, 2))
                log.log(schema.entity(schema.CONTAINER_MASK, view=view), poly, frame=f)
                box = np.r_[poly.min(axis=0), poly.max(axis=0)]
                log.log(schema.entity(schema.CONTAINER_BOX, view=view), box, frame=f)
                if fl.gt:
                    log.log(schema.entity(schema.GT_CONTAINER_MASK, view=view),
                            _poly(_px(c, view), (40.0, 50.0)), frame=f)
                    log.log(schema.entity(schema.GT_JUG_MASK, view=view),
                            _poly(_px(JUG, view), (25.0, 90.0)), frame=f)
                if fl.images and video_of is None:
                    log.log(schema.entity(schema.CAMERA_IMAGE, view=view),
                            _jpeg(view, f, box), frame=f)
        # simulation frames (the recording's last poses held after it ends)
        n_sim_frames = N_STEPS // LOG_EVERY
        for f in range(n_sim_frames):
            hands = hands_by_frame[min(f, N_FRAMES - 1)]
            for side in schema.SIDES:
                log.log(schema.entity(schema.SIM_HAND_KEYPOINTS, side=side), hands[side], frame=f)
            region = np.array([-0.04, 0.02, 1.0])
            if fl.target_switch and 45 <= f <= 50:
                region = np.array([0.03, 0.05, 2.0])
            if fl.no_region and f >= 20:
                region = np.array([np.nan, np.nan, 0.0])
            c = container_position(f)
            target = c + [0, 0, (region[0] + region[1]) / 2]
            if f * LOG_EVERY <= GRASP_STEP:
                log.log(schema.SAFE_REGION_INTERVAL, region, frame=f)
                log.log(schema.GRASP_TARGET, target[None], frame=f)
        executed = not (fl.no_region or fl.arm_stuck)
        phase_steps = {0: "approach"}
        if executed:
            phase_steps.update({GRASP_STEP: "grasp", RELEASE_CONSTRAINT_STEP: "hold",
                                DELIVER_STEP: "deliver", RELEASE_STEP: "release", 1152: "done"})
        distances = []
        measured = 14.2
        for step in range(0, N_STEPS, LOG_EVERY):
            if step in phase_steps:
                log.log(schema.PHASE, phase_steps[step], step=step)
                log.event("phase", step=step, phase=phase_steps[step])
            f = step // LOG_EVERY
            if executed:
                approach = 0.5 - 0.46 * min(step / GRASP_STEP, 1.0)
                d = approach if step <= GRASP_STEP else 0.04 + (step - GRASP_STEP) * 0.0005
            else:
                d = 0.5 - 0.25 * min(step / 300, 1.0)  # held back 0.25 m away
            hand = 0.0
            if fl.switch_contact and 400 <= step <= 440:
                d, hand = 0.0, 0.8
            row = np.array([d + 0.05, d, d])
            log.log(schema.HAND_DISTANCE, row, step=step)
            distances.append(row[2])
            held = executed and GRASP_STEP + 100 <= step < RELEASE_STEP
            cont = measured if held else (2.0 if executed and GRASP_STEP <= step < RELEASE_STEP
                                          else 0.0)
            if held and fl.slip and 800 <= step < 840:
                cont = 0.0
            if held and fl.drop and step >= 800:
                cont = 0.0
            log.log(schema.CONTACT_FORCES, np.array([cont, 0.0, hand, 0.0]), step=step)
            pos = container_position(f) if not fl.mismatch else container_position(0) + [-0.3, 0, 0]
            log.log(schema.SIM_CONTAINER_POSE, np.r_[pos, 0, 0, 0, 1.0], step=step)
            log.log(schema.GRIPPER, np.array([0.085 if step < GRASP_STEP else 0.07, 0.07,
                                              0.5 if step >= GRASP_STEP else 0.0]), step=step)
            log.log(schema.ROBOT_JOINTS, np.full(6, 0.001 * step), step=step)
            if fl.images:
                links = np.array([[0.0, 0.8, 0.625 + 0.1 * i, 0, 0, 0, 1] for i in range(6)])
                links[-1, :3] = container_position(f) + [0, 0.05 + d, 0]
                log.log(schema.ROBOT_LINKS, links, step=step)
            if executed and step == GRASP_STEP:
                log.event("grasp", step=step, force_n=est_mass * 37.71)
            if executed and step == RELEASE_CONSTRAINT_STEP:
                log.event("release_constraint", step=step)
                g_sum = params.g + params.a_max
                log.log(schema.GRASP_FORCES, np.array([est_mass * g_sum, true_mass * g_sum,
                                                       measured, 0.55]), step=step)
        if fl.no_region:
            log.event("no_safe_region", step=160, level="warn")
        if fl.arm_stuck:
            log.event("ik_residual", step=30 * LOG_EVERY, level="warn", residual_m=0.034,
                      phase="approach", toward_grasp=True)  # fmt: skip
        dist_m, tilt = 0.6 if fl.miss else 0.045, 1.0 if fl.tip_over else 0.05
        if executed:
            log.log(schema.DELIVERY, np.array([dist_m, tilt]), step=RELEASE_STEP)
        outcome = "delivered"
        if not executed:
            outcome = "not_executed"
        elif fl.drop:
            outcome = "dropped"
        elif fl.tip_over:
            outcome = "tipped_over"
        elif fl.miss:
            outcome = "missed"
        end = N_STEPS - LOG_EVERY
        log.log(schema.OUTCOME, outcome, step=end)
        log.event("outcome", step=end, outcome=outcome,
                  **({"reason": "no safe grasp region"} if fl.no_region else {}))
        m = Measurements(
            estimated_mass_kg=est_mass, true_mass_kg=true_mass,
            min_hand_distance_m=float(np.min(distances)),
            grasp_hand_distance_m=float(distances[GRASP_STEP // LOG_EVERY]) if executed
            else math.nan,
            measured_force_n=measured if executed else math.nan,
            delivery_distance_m=dist_m if executed else math.nan,
            delivery_tilt_rad=tilt if executed else math.nan, executed=executed,
        )
        log.log(schema.SCORES, scores_from_measurements(m, params).as_array(), step=end)
        _ = Event  # the events above go through log.event
        return dict(log.paths)


REPO = Path(__file__).resolve().parents[2]
RECORDINGS = REPO / "recordings"


def simulate(recording: str, out_dir: Path, *extra: str) -> Path:
    """Run the real ``handover simulate`` on oracle estimates of a sample recording
    (or a ``scripted:<case>`` of ``sim/scripted.py``); returns ``out_dir``."""
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("handover")
    if recording.startswith("scripted:"):
        source = [recording, "--estimates", "scripted"]
    else:
        source = [str(RECORDINGS / recording), "--estimates", "oracle"]
    cmd = [str(exe), "simulate", *source, "--out", str(out_dir), *extra]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr[-2000:]}")
    return out_dir
