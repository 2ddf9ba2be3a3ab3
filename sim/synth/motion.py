"""Scripted, smooth motion of a synthetic recording: per-frame poses (pure, seeded).

World = board frame (table top z = 0, person at -y facing +y, robot at +y).
One hand (the *container hand*) picks up or holds the container and hands it
over towards the robot; the other (the *jug hand*) pours from the jug.

Scenario 1 (file s0): the container stands on the table; the jug hand lifts
the jug, pours (the filling rises), puts the jug back; the container hand
grips the container, lifts it and hands it over. Scenario 2 (s1): the
container hand holds the container in the air from the start while the other
hand pours into it, then hands it over. Empty recordings (fi0) skip pouring.

Every movement uses a minimum-jerk time law (smooth start and stop) plus a
millimetre tremor; keypoints come from :mod:`sim.hand_pose`.

>>> import numpy as np
>>> p = sample_params("C1", 1, "water", 0.9, 60, np.random.default_rng(0))
>>> m = build_motion(p)
>>> m.hands_m.shape, m.container_pose.shape, 0 < m.handover_start_frame < 60
((60, 2, 21, 3), (60, 7), True)
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import PchipInterpolator
from scipy.spatial.transform import Rotation

from replay.container_shape import container_shape
from replay.jug import JUG_HANDLE_RADIUS_M, JUG_HANDLE_X_M, JUG_HEIGHT_M, JUG_SPOUT_M
from replay.schema import FRAME_RATE_HZ
from sim.hand_pose import grip_pose, open_pose

FloatArray = NDArray[np.float64]

# Jug geometry (jug frame: origin at the centroid = axis at half height, z up, spout at +x):
# the catalog numbers of replay.jug.
SIDES = ("left", "right")
CASES = ("clear_region", "disjoint_regions", "no_region", "jug_crossing")


@dataclasses.dataclass(frozen=True)
class ScriptParams:
    """Everything that varies between recordings (metres, radians, frames)."""

    container_id: str
    scenario: int  # 1 (s0) or 2 (s1)
    filling: str
    level: float
    n_frames: int
    container_hand: str  # "left" / "right": the hand that hands the container over
    grip_frac: float  # grip height (knuckle-line middle) as a fraction of the height
    grip_spread: float
    hand_scale: float
    approach_rad: float  # angle of the container hand's approach from behind (0 = +y)
    container_xy_m: tuple[float, float]
    hold_base_z_m: float  # scenario 2: height of the container's base while held
    handover_m: tuple[float, float, float]  # container centroid at the end of the hand-over
    jug_rest_xy_m: tuple[float, float]
    jug_crossing: bool  # the jug passes in front of the container in one view
    pour_tilt_rad: float
    timing: tuple[float, ...]  # phase boundaries, fractions of the recording
    tremor_seed: int


@dataclasses.dataclass(frozen=True)
class Motion:
    """Per-frame state. Poses are (T, 7) x, y, z m + quaternion xyzw; hands (T, 2, 21, 3)
    ordered (left, right); ``level`` (T,) current filling level; ``stream_m`` (T, 2, 3)
    pour stream top and bottom (NaN when not pouring)."""

    params: ScriptParams
    container_pose: FloatArray
    jug_pose: FloatArray
    hands_m: FloatArray
    level: FloatArray
    stream_m: FloatArray
    handover_start_frame: int
    crossing_view: int  # 0 when the jug does not cross

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.container_pose.shape[0])


def min_jerk(u: FloatArray | float) -> FloatArray:
    """Minimum-jerk time law 10u³ − 15u⁴ + 6u⁵ of u clipped to [0, 1]."""
    u = np.clip(np.asarray(u, np.float64), 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def _ramp(frames: FloatArray, start: float, end: float) -> FloatArray:
    return min_jerk((frames - start) / max(end - start, 1e-9))


def _path(waypoints: list[FloatArray], s: FloatArray) -> FloatArray:
    """Smooth path through waypoints (chord-length PCHIP), sampled at s in [0, 1]."""
    pts = np.asarray(waypoints, np.float64)
    if len(pts) == 2:
        line: FloatArray = pts[0] + (pts[1] - pts[0]) * s[:, None]
        return line
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    knots = chord / chord[-1]
    return np.asarray(PchipInterpolator(knots, pts, axis=0)(s), np.float64)


def _tremor(rng: np.random.Generator, t: FloatArray, amp_m: float) -> FloatArray:
    out = np.zeros((t.size, 3))
    for _ in range(3):
        freq = rng.uniform(0.3, 1.6)
        phase = rng.uniform(0, 2 * np.pi, 3)
        out += amp_m / 3 * np.sin(2 * np.pi * freq * t[:, None] + phase[None, :])
    return out


def _rest_pose(side: str, scale: float) -> FloatArray:
    sign = -1.0 if side == "left" else 1.0
    wrist = (sign * 0.30, -0.36, 0.016)
    return open_pose(side, wrist, direction=(-sign * 0.35, 1.0, 0.0), palm_normal=(0, 0, -1),
                     spread=0.6, scale=scale)  # fmt: skip


def _jug_matrices(yaw_rad: FloatArray, tilt_rad: FloatArray) -> FloatArray:
    """Rotation matrices (T, 3, 3) Rz(yaw) @ Ry(tilt) of the jug (tilt > 0 lowers the spout)."""
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    ct, st = np.cos(tilt_rad), np.sin(tilt_rad)
    z, o = np.zeros_like(cy), np.ones_like(cy)
    rz = np.stack([np.stack([cy, -sy, z], -1), np.stack([sy, cy, z], -1),
                   np.stack([z, z, o], -1)], -2)  # fmt: skip
    ry = np.stack([np.stack([ct, z, st], -1), np.stack([z, o, z], -1),
                   np.stack([-st, z, ct], -1)], -2)  # fmt: skip
    return np.asarray(rz @ ry, np.float64)


def default_timing(scenario: int) -> tuple[float, ...]:
    """Phase boundaries (fractions of the recording) of a scenario.

    (jug reach start, jug lift, pour start, pour end, jug back, jug released,
    container reach start, grip closed, hand-over start, hand-over end).
    """
    if scenario == 1:
        return (0.02, 0.11, 0.28, 0.45, 0.58, 0.70, 0.52, 0.69, 0.72, 0.93)
    return (0.02, 0.11, 0.28, 0.45, 0.59, 0.71, 0.0, 0.0, 0.66, 0.91)


def sample_params(
    container_id: str,
    scenario: int,
    filling: str,
    level: float,
    n_frames: int,
    rng: np.random.Generator,
    grip_frac: float | None = None,
    jug_crossing: bool | None = None,
    container_hand: str | None = None,
) -> ScriptParams:
    """Draw the varying parameters of one recording from ``rng`` (explicit overrides win)."""
    hand = container_hand or str(rng.choice(SIDES, p=[0.65, 0.35]))
    sign = -1.0 if hand == "left" else 1.0  # container hand's side of the person (x)
    timing = np.array(default_timing(scenario))
    timing = np.clip(timing + rng.uniform(-0.015, 0.015, timing.size) * (timing > 0), 0.0, 0.97)
    return ScriptParams(
        container_id=container_id,
        scenario=scenario,
        filling=filling,
        level=level,
        n_frames=n_frames,
        container_hand=hand,
        grip_frac=float(rng.uniform(0.2, 0.8) if grip_frac is None else grip_frac),
        grip_spread=float(rng.uniform(0.75, 1.1)),
        hand_scale=float(rng.uniform(0.92, 1.08)),
        approach_rad=float(sign * rng.uniform(0.5, 1.1)),
        container_xy_m=(float(sign * rng.uniform(0.0, 0.05)), float(rng.uniform(-0.13, -0.07))),
        hold_base_z_m=float(rng.uniform(0.10, 0.16)),
        handover_m=(
            float(rng.uniform(-0.05, 0.05)),
            float(rng.uniform(0.10, 0.18)),
            float(rng.uniform(0.24, 0.32)),
        ),
        jug_rest_xy_m=(float(-sign * rng.uniform(0.24, 0.32)), float(rng.uniform(-0.26, -0.18))),
        jug_crossing=bool(rng.random() < 0.2 if jug_crossing is None else jug_crossing),
        pour_tilt_rad=float(rng.uniform(1.55, 1.9)),
        timing=tuple(float(v) for v in timing),
        tremor_seed=int(rng.integers(0, 2**31 - 1)),
    )


def build_motion(p: ScriptParams) -> Motion:
    """Per-frame poses of the container, the jug and both hands for ``p``."""
    shape = container_shape(p.container_id)
    h = shape.height_m
    n = p.n_frames
    f = np.arange(n, dtype=np.float64)
    tt = [v * (n - 1) for v in p.timing]
    t_reach_jug, t_lift, t_pour0, t_pour1, t_back, t_release, t_reach_c, t_grip, t_ho0, t_ho1 = tt
    pours = p.filling != "none" and p.level > 0
    rng = np.random.default_rng(p.tremor_seed)
    time_s = f / FRAME_RATE_HZ
    sign = -1.0 if p.container_hand == "left" else 1.0
    jug_side = "right" if p.container_hand == "left" else "left"

    # ---------------- container: base position per frame
    cx, cy = p.container_xy_m
    start_base = np.array([cx, cy, 0.0 if p.scenario == 1 else p.hold_base_z_m])
    end_base = np.array(p.handover_m) - [0.0, 0.0, shape.centroid_z_m]
    base = np.tile(start_base, (n, 1))
    if p.scenario == 1:
        lift = _ramp(f, t_grip, t_ho0)
        base[:, 2] += 0.03 * lift
    ho = _ramp(f, t_ho0, t_ho1)
    base = base + (end_base - base) * ho[:, None]
    held = np.ones(n, bool) if p.scenario == 2 else f >= t_grip
    tremor_c = _tremor(rng, time_s, 0.0015) * held[:, None]
    base = base + tremor_c
    if p.scenario == 1:
        base[~held] = start_base  # on the table: no tremor
    centroid = base + [0.0, 0.0, shape.centroid_z_m]
    container_pose = np.concatenate([centroid, np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))], axis=1)

    # ---------------- container hand
    grip_z = p.grip_frac * h
    radius = float(shape.outer_radius_at(grip_z))
    # approach is the direction from the hand towards the axis: the hand is behind (-y) and
    # to its own side (sign * x), so it points towards +y and -sign * x.
    approach = np.array([-sign * abs(np.sin(p.approach_rad)), np.cos(p.approach_rad)])
    grip0 = grip_pose(p.container_hand, (0.0, 0.0), radius, grip_z, approach,
                      spread=p.grip_spread, scale=p.hand_scale)  # fmt: skip
    pre0 = grip_pose(p.container_hand, (0.0, 0.0), radius, grip_z, approach,
                     spread=p.grip_spread, wrap=0.35, scale=p.hand_scale)  # fmt: skip
    pre0 = pre0 - np.array([approach[0], approach[1], 0.0]) * 0.07 + [0.0, 0.0, 0.03]
    rest_c = _rest_pose(p.container_hand, p.hand_scale)
    hand_c = grip0[None] + base[:, None, :]
    if p.scenario == 1:
        at_pick = grip0 + start_base
        pre = pre0 + start_base
        s_reach = _ramp(f, t_reach_c, t_reach_c + 0.7 * (t_grip - t_reach_c))[:, None, None]
        s_close = _ramp(f, t_reach_c + 0.7 * (t_grip - t_reach_c), t_grip)[:, None, None]
        approaching = rest_c + (pre - rest_c) * s_reach
        approaching = approaching + (at_pick - pre) * s_close
        hand_c = np.where(held[:, None, None], hand_c, approaching)
        # hand tremor while moving freely
        hand_c = hand_c + (_tremor(rng, time_s, 0.001) * ~held[:, None])[:, None, :]

    # ---------------- jug
    jx, jy = p.jug_rest_xy_m
    rest_yaw = np.arctan2(-jy + cy, -jx + cx)  # spout towards the container at rest
    jug_rest = np.array([jx, jy, 0.5 * JUG_HEIGHT_M])
    # pour from behind the container (the person's side), spout towards +y
    pour_yaw = 0.5 * np.pi
    jug_pos = np.tile(jug_rest, (n, 1))
    jug_yaw = np.full(n, rest_yaw)
    jug_tilt = np.zeros(n)
    level = np.zeros(n)
    stream = np.full((n, 2, 3), np.nan)
    crossing_view = 0
    if pours:
        tilt0 = 0.9  # tilt at the start of the pour
        start_target = np.array([
            np.interp(t_pour0, f, base[:, 0]),
            np.interp(t_pour0, f, base[:, 1]) - 0.012,
            np.interp(t_pour0, f, base[:, 2]) + h + 0.045,
        ])  # fmt: skip
        r0 = _jug_matrices(np.array([pour_yaw]), np.array([tilt0]))[0]
        pour_start_pos = start_target - r0 @ JUG_SPOUT_M
        waypoints = [jug_rest]
        if p.jug_crossing:
            # swing the jug low in front of the container, between it and one camera
            crossing_view = 1 if sign < 0 else 2  # the jug is on the person's right -> view 1
            cam_dir = np.array([-sign * 0.44, 0.86])
            cam_dir /= np.linalg.norm(cam_dir)
            front = np.array([cx, cy]) + cam_dir * 0.20  # off the other view's line of sight
            waypoints.append(np.array([front[0], front[1], shape.centroid_z_m + base[0, 2] + 0.01]))
        else:
            waypoints.append(0.5 * (jug_rest + pour_start_pos) + [0.0, 0.0, 0.03])
        waypoints.append(pour_start_pos)
        s_go = _ramp(f, t_lift, t_pour0)
        going = (f >= t_lift) & (f < t_pour0)
        jug_pos[going] = _path(waypoints, s_go[going])
        jug_yaw[going] = rest_yaw + (pour_yaw - rest_yaw) * s_go[going]
        jug_tilt[going] = tilt0 * s_go[going]
        pouring = (f >= t_pour0) & (f < t_pour1)
        s_pour = np.clip((f - t_pour0) / max(t_pour1 - t_pour0, 1e-9), 0.0, 1.0)
        idx = np.nonzero(pouring)[0]
        tilts = tilt0 + (p.pour_tilt_rad - tilt0) * min_jerk(s_pour[idx])
        spout_local = _jug_matrices(np.full(idx.size, pour_yaw), tilts) @ JUG_SPOUT_M
        targets = np.stack([base[idx, 0], base[idx, 1] - 0.012, base[idx, 2] + h + 0.045], axis=1)
        jug_pos[idx] = targets - spout_local
        jug_yaw[idx] = pour_yaw
        jug_tilt[idx] = tilts
        level = p.level * np.clip((f - t_pour0 - 2) / max(t_pour1 - t_pour0 - 4, 1e-9), 0.0, 1.0)
        flowing = pouring & (f >= t_pour0 + 2) & (f < t_pour1 - 2)
        top = targets[flowing[idx]]  # the spout stays above the rim while pouring
        bottom = top.copy()
        bottom[:, 2] = base[flowing, 2] + h - 0.01
        stream[flowing] = np.stack([top, bottom], axis=1)
        end_pos = jug_pos[pouring][-1] if pouring.any() else pour_start_pos
        back = f >= t_pour1
        s_back = _ramp(f, t_pour1, t_back)
        back_way = [end_pos, *waypoints[-2:0:-1], jug_rest]
        jug_pos[back] = _path(back_way, s_back[back])
        jug_yaw[back] = pour_yaw + (rest_yaw - pour_yaw) * s_back[back]
        jug_tilt[back] = p.pour_tilt_rad * (1.0 - s_back[back])
        moving = (f >= t_lift) & (f < t_back)
        jug_pos = jug_pos + _tremor(rng, time_s, 0.0012) * moving[:, None]
    jug_rm = _jug_matrices(jug_yaw, jug_tilt)  # (T, 3, 3)
    jug_quat = Rotation.from_matrix(jug_rm).as_quat()
    jug_pose = np.concatenate([jug_pos, jug_quat], axis=1)

    # ---------------- jug hand (grips the handle, in the jug frame)
    rest_j = _rest_pose(jug_side, p.hand_scale)
    handle_local = grip_pose(jug_side, (JUG_HANDLE_X_M, 0.0), JUG_HANDLE_RADIUS_M, 0.0,
                             approach=(1.0, 0.0), spread=0.8, scale=p.hand_scale)  # fmt: skip
    on_jug = jug_pos[:, None, :] + np.einsum("tij,kj->tki", jug_rm, handle_local)
    if pours:
        to_jug = _ramp(f, t_reach_jug, t_lift)[:, None, None]
        away = _ramp(f, t_back, t_release)[:, None, None]
        at_rest_jug = on_jug[0]
        hand_j = rest_j + (at_rest_jug - rest_j) * to_jug
        hand_j = np.where(((f >= t_lift) & (f < t_back))[:, None, None], on_jug, hand_j)
        after = f >= t_back
        hand_j[after] = on_jug[after] + (rest_j - on_jug[after]) * away[after]
    else:
        hand_j = np.tile(rest_j, (n, 1, 1))
    hand_j = hand_j + _tremor(rng, time_s, 0.0008)[:, None, :]

    hands = np.zeros((n, 2, 21, 3))
    ci = SIDES.index(p.container_hand)
    hands[:, ci] = hand_c
    hands[:, 1 - ci] = hand_j
    return Motion(
        params=p,
        container_pose=container_pose,
        jug_pose=jug_pose,
        hands_m=hands,
        level=level,
        stream_m=stream,
        handover_start_frame=int(np.ceil(t_ho0)),
        crossing_view=crossing_view,
    )
