"""The approach phase of an episode: safe region → goal → pre-grasp → trigger (DESIGN §4–5).

Called once per frame by ``sim.episode`` while approaching; returns the TCP target (world, m)
and, within ``trigger_m`` of the goal, starts the grasp (effort from the inverse force model,
commanded width a bit tighter than the estimated width at g_z).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from replay import schema
from replay.estimates import Estimates
from replay.scoring import grasp_force_n
from sim import robot_model as rm
from sim.effort import EffortModel
from sim.episode_log import FrameLogger
from sim.episode_state import MAX_REACH_M, EpisodeConfig, State
from sim.person import PersonTrack
from sim.safe_region import SafeRegion, graspable_interval, safe_grasp_region, width_at_height
from sim.scene import TABLE_TOP_Z_M

FloatArray = NDArray[np.float64]

OPEN_CLEARANCE_M = 0.005
"""The open pads must clear the container by this much in all (2.5 mm a side) where they
close: to go around it while the person still moves it, and to let go of it again."""


def approach_target(
    st: State, cfg: EpisodeConfig, est: Estimates, track: PersonTrack, pf: int,
    t: FloatArray, base: FloatArray, shoulder: FloatArray, tcp: FloatArray,
    flog: FrameLogger, frame: int,
) -> FloatArray:  # fmt: skip
    region: SafeRegion = safe_grasp_region(
        t, est.shape_points_m, [track.hands_m[pf, 0], track.hands_m[pf, 1]], est.width_max_m
    )
    flog.region(frame, region)
    u = base - t
    u[2] = 0.0
    u /= max(float(np.linalg.norm(u)), 1e-9)
    goal: FloatArray | None
    if cfg.safe_grasp:
        goal = region.target_m.copy() if region.exists else None
        if region.exists != st.had_region and not region.exists:
            flog.log.event("no_safe_region", step=st.step, level="warn", frame=frame)
            st.events.append("no_safe_region")
        if region.exists and st.prev_part is not None and region.n_parts == 2:
            idx, z_prev = st.prev_part
            if region.part_index != idx and abs(region.target_m[2] - z_prev) > 0.02:
                flog.log.event("target_switch", step=st.step, level="warn",
                               from_z_m=z_prev, to_z_m=float(region.target_m[2]))  # fmt: skip
                st.events.append("target_switch")
        if region.exists:
            st.prev_part = (region.part_index, float(region.target_m[2]))
        st.had_region = region.exists
    else:
        goal = t.copy()
    if frame < cfg.start_frame:
        return tcp
    if goal is not None:
        # what the pads meet over their height: the simulated body's width there (the
        # estimated profile at g_z alone misses a cup widening within the pads' 2.2 cm)
        fit = st.grip_profile_m if st.grip_profile_m is not None else est.width_profile_m
        open_max = rm.GRIPPER_STROKE_M - OPEN_CLEARANCE_M
        width = width_at_height(float(goal[2]), t, est.shape_points_m, fit)
        if math.isfinite(width) and width > open_max and cfg.safe_grasp:
            # aim at the middle of the part of the region the open pads can close on
            part = graspable_interval(region.z_min_m, region.z_max_m, t, est.shape_points_m,
                                      fit, open_max)  # fmt: skip
            if part is not None:
                goal[2] = 0.5 * (part[0] + part[1])
                width = width_at_height(float(goal[2]), t, est.shape_points_m, fit)
        if math.isfinite(width) and width > open_max:
            if not st.too_wide:
                flog.log.event("no_safe_region", step=st.step, level="warn", frame=frame,
                               reason="too_wide", width_m=width)  # fmt: skip
                st.events.append("no_safe_region")
            st.too_wide = True
            goal = None
        else:
            st.too_wide = False
    if goal is None:
        st.stage = "pre"
        st.goal_m = None
        return t + cfg.hold_standoff_m * u
    # the person is still bringing the container: keep the stand-off until it settles
    lag = min(pf, 10)  # over 1/3 s: robust to frame-to-frame estimate noise
    back = track.centroid_m[pf - lag]
    speed = float(np.linalg.norm(t - back)) * schema.FRAME_RATE_HZ / max(lag, 1)
    if speed > cfg.max_person_speed_m_s:
        st.stage = "pre"
        return goal + cfg.hold_standoff_m * u
    reach = float(np.linalg.norm(goal - shoulder))
    if reach > MAX_REACH_M or goal[2] < TABLE_TOP_Z_M + 0.02:
        st.out_of_reach_frames += 1
        if st.out_of_reach_frames >= schema.FRAME_RATE_HZ:  # out of reach for a second
            flog.log.event("error", step=st.step, level="error",
                           message=f"grasp target {np.round(goal, 3).tolist()} out of reach")
            st.outcome = "unreachable"
        return t + cfg.hold_standoff_m * u
    st.out_of_reach_frames = 0
    st.goal_m = goal
    pre = goal + cfg.standoff_m * u
    if st.stage == "pre":
        if float(np.linalg.norm(tcp - pre)) < 0.02:
            st.stage = "in"
        return pre
    if float(np.linalg.norm(tcp - goal)) < cfg.trigger_m:
        start_grasp(st, cfg, est, goal, t, flog)
        return tcp
    return goal


def start_grasp(
    st: State, cfg: EpisodeConfig, est: Estimates, goal: FloatArray, t: FloatArray,
    flog: FrameLogger,
) -> None:  # fmt: skip
    width = width_at_height(float(goal[2]), t, est.shape_points_m, est.width_profile_m)
    if not math.isfinite(width):
        width = float(est.width_max_m)
    st.commanded_width_m = max(width - cfg.tighter_m, 0.0)
    st.predicted_force_n = float(grasp_force_n(float(est.mass_kg)))
    model: EffortModel = flog.effort_model
    st.effort = cfg.effort_override if cfg.effort_override is not None else model.effort_for(
        st.predicted_force_n
    )
    st.grasp_hand_distance_m = flog.hand_distance_now_m
    # first GRASP_FORCES row marks the grasp time (measured force follows after the hold)
    required_n = float(grasp_force_n(flog.true_mass_kg))
    flog.log.log(schema.GRASP_FORCES, [st.predicted_force_n, required_n, math.nan, st.effort],
                 step=st.step)  # fmt: skip
    flog.commanded_width_m, flog.effort = st.commanded_width_m, st.effort
    flog.log.event("grasp", step=st.step, width_m=width, commanded_width_m=st.commanded_width_m,
                   effort_n=st.effort, predicted_force_n=st.predicted_force_n)  # fmt: skip
    st.events.append("grasp")
    st.phase, st.phase_frames = "grasp", 0
    flog.phase(st.step, "grasp")
