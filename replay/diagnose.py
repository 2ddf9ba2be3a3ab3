"""Automatic failure analysis of one episode: pure detectors ``Episode -> list[Finding]``.

One detector per kind of failure (see :data:`DETECTORS`); :func:`diagnose` runs
them all. The simulation-side detectors live here, the perception-side ones
(wrong object, hand pose, perception–simulation mismatch) in
:mod:`replay.diagnose_perception`. Thresholds are in :class:`Thresholds`
(units in the names).

Example::

    from replay.log import read_episode
    from replay.diagnose import diagnose
    for f in diagnose(read_episode("out/run.mcap")):
        print(f.kind, f.frames, f.severity, f.summary)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from replay import schema
from replay.diagnose_perception import (
    detect_hand_pose_failures,
    detect_perception_sim_mismatch,
    detect_wrong_object,
)
from replay.findings import (
    Finding,
    channel,
    column,
    events,
    grasp_frame,
    last_frame,
    merge_close,
    outcome,
    phase_at,
    runs,
)
from replay.log import Episode
from replay.scoring import DEFAULTS
from replay.thresholds import DEFAULT_THRESHOLDS, Thresholds

__all__ = ["DETECTORS", "Finding", "Thresholds", "diagnose"]


def _hand_contact_after(ep: Episode, frame: int, th: Thresholds) -> dict[str, Any] | None:
    """First robot–hand contact at or after ``frame``: from forces, distance or events."""
    forces = channel(ep, schema.CONTACT_FORCES)
    if forces is not None and len(forces.frames):
        hand = np.nanmax(column(forces, "left_hand_n", "right_hand_n"), axis=1)
        hit = np.flatnonzero((np.asarray(forces.frames) >= frame) & (hand > th.contact_n))
        if hit.size:
            i = int(hit[0])
            return {"frame": int(forces.frames[i]), "hand_force_n": float(hand[i]),
                    "source": schema.CONTACT_FORCES.path}
    for f, _, _ev in events(ep, "hand_contact"):
        if f >= frame:
            return {"frame": f, "source": "events:hand_contact"}
    dist = channel(ep, schema.HAND_DISTANCE)
    if dist is not None and len(dist.frames):
        d = column(dist, "min_m")
        hit = np.flatnonzero((np.asarray(dist.frames) >= frame) & (d <= th.contact_distance_m))
        if hit.size:
            i = int(hit[0])
            return {"frame": int(dist.frames[i]), "distance_m": float(d[i]),
                    "source": schema.HAND_DISTANCE.path}
    return None


def detect_target_switching(ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """The grasp target jumping between disjoint parts of the safe region.

    A switch is a frame whose chosen interval ``[z_min_m, z_max_m]`` does not
    overlap the previous frame's while the region has two or more disjoint parts
    in one of the two frames (``n_parts_1``: one region sliding as the hand moves
    is not a switch), or (without intervals) a grasp-target jump above
    ``th.target_jump_m``. Switches within ``th.merge_gap_frames`` are one
    finding; it is an error when a robot–hand contact follows.
    """
    interval = channel(ep, schema.SAFE_REGION_INTERVAL)
    target = channel(ep, schema.GRASP_TARGET)
    switches: list[tuple[int, dict[str, Any]]] = []
    if interval is not None and len(interval.frames) > 1:
        z_min_m, z_max_m = column(interval, "z_min_m"), column(interval, "z_max_m")
        n_parts = column(interval, "n_parts_1")
        frames = np.asarray(interval.frames)
        valid = np.flatnonzero(~np.isnan(z_min_m))
        for a, b in zip(valid[:-1], valid[1:], strict=True):
            lo_a, hi_a, lo_b, hi_b = z_min_m[a], z_max_m[a], z_min_m[b], z_max_m[b]
            disjoint = lo_b > hi_a + th.region_gap_m or hi_b < lo_a - th.region_gap_m
            several = max(n_parts[a], n_parts[b]) >= 2 or np.isnan(n_parts[b])
            if disjoint and several:
                switches.append((int(frames[b]), {
                    "from_interval_m": [lo_a, hi_a], "to_interval_m": [lo_b, hi_b],
                    "n_parts": n_parts[b], "n_parts_before": n_parts[a]}))
    elif target is not None and len(target.frames) > 1:
        g = np.asarray(target.values, dtype=np.float64).reshape(-1, 3)  # x, y, z m
        target_z_m = g[:, 2]
        jump = np.abs(np.diff(target_z_m))
        for i in np.flatnonzero(jump > th.target_jump_m):
            switches.append((int(target.frames[i + 1]), {"target_jump_m": float(jump[i])}))
    switches += [(f, {"event": ev.detail}) for f, _, ev in events(ep, "target_switch")
                 if all(abs(f - s) > 0 for s, _ in switches)]
    if not switches:
        return []
    switches.sort(key=lambda s: s[0])
    groups = merge_close([(f, f) for f, _ in switches], th.merge_gap_frames)
    findings = []
    for start, end in groups:
        inside = [e for f, e in switches if start <= f <= end]
        contact = _hand_contact_after(ep, start, th)
        findings.append(Finding(
            "target_switching", start, end, "error" if contact else "warn",
            f"grasp target switched between disjoint safe regions {len(inside)}x"
            + (f"; robot touched the hand at frame {contact['frame']}" if contact else
               "; no hand contact followed"),
            {"n_switches": len(inside), "switches": inside[:5],
             "hand_contact_follows": contact is not None, "hand_contact": contact},
        ))
    return findings


def detect_no_safe_region(ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """Frames without a safe grasp region; an error when the robot was held back for good."""
    interval = channel(ep, schema.SAFE_REGION_INTERVAL)
    findings: list[Finding] = []
    held_back = outcome(ep) == "not_executed"
    if interval is not None and len(interval.frames):
        lo, hi = column(interval, "z_min_m", "z_max_m").T
        frames = np.asarray(interval.frames)
        missing = np.isnan(lo) | np.isnan(hi)
        for a, b in runs(missing, th.min_run_frames):
            final = b == len(frames) - 1
            n = b - a + 1
            severity = "error" if final and held_back else ("warn" if n >= 15 else "info")
            findings.append(Finding(
                "no_safe_region", int(frames[a]), int(frames[b]), severity,
                f"no safe grasp region for {n} frames"
                + ("; robot held back (no grasp executed)" if final and held_back else ""),
                {"n_frames": n, "fraction_of_episode": n / len(frames),
                 "until_end": bool(final), "outcome": outcome(ep)},
            ))
    elif held_back:
        flagged = events(ep, "no_safe_region")
        if flagged:
            findings.append(Finding("no_safe_region", flagged[0][0], flagged[-1][0], "error",
                                    "robot held back: no safe region (from events)",
                                    {"n_events": len(flagged)}))
    return findings


def detect_not_executed(ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """NE: the run ended without a grasp (outcome ``not_executed`` or no grasp at all)."""
    result = outcome(ep)
    if grasp_frame(ep) is not None and result != "not_executed":
        return []
    if result is None and channel(ep, schema.PHASE) is None:
        return []  # not a simulated run (perception only): nothing to say
    if result is None and ep.truncated:
        return []  # cut before its outcome: the grasp may have come after the cut
    phases = phase_at(ep)
    start = phases[-1][0] if phases else 0
    reason: Any = None
    for _, _, ev in events(ep, "outcome"):
        reason = ev.detail.get("reason", reason)
    dist = channel(ep, schema.HAND_DISTANCE)
    min_d = (float(np.nanmin(column(dist, "min_m")))
             if dist is not None and len(dist.frames) else None)
    return [Finding(
        "not_executed", start, last_frame(ep), "error",
        f"no grasp executed (NE); last phase {phases[-1][2] if phases else 'unknown'}"
        + (f"; reason: {reason}" if reason else ""),
        {"outcome": result, "last_phase": phases[-1][2] if phases else None, "reason": reason,
         "closest_hand_distance_m": min_d},
    )]


def detect_arm_cannot_follow(ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """The arm missing its commanded TCP path (the simulator's ``ik_residual`` events: the
    IK solution left the TCP > 1 cm off for several frames). An error when it happened on
    the way to a grasp that never came, else a warning."""
    found = events(ep, "ik_residual")
    if not found:
        return []
    blocked = grasp_frame(ep) is None and any(ev.detail.get("toward_grasp") for _, _, ev in found)
    residuals = [ev.detail.get("residual_m") for _, _, ev in found]
    worst = max((float(r) for r in residuals if isinstance(r, int | float)), default=math.nan)
    frames = [f for f, _, _ in found]
    return [Finding(
        "arm_cannot_follow", frames[0], frames[-1], "error" if blocked else "warn",
        f"the arm could not follow its path {len(found)}x (IK residual ≥ {worst * 100:.1f} cm)"
        + ("; no grasp followed" if blocked else ""),
        {"streaks": len(found), "residual_m": worst, "blocked_grasp": blocked},
    )]


def detect_slip_or_drop(ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """The container slipping or dropping after the person's constraint is released.

    From ``slip``/``drop`` events and the outcome, and from the measurements:
    the container contact force falling below ``th.lost_contact_n`` while the
    robot should hold it (between the release of the person's constraint and
    the robot's own release) — a short loss is a slip, a loss that lasts to
    the release is a drop. A drop is an error; a slip is an error unless the container was
    delivered all the same (then a warning).
    """
    found: dict[str, Finding] = {}
    # a slip the container survived (delivered all the same) is for a person to look at
    slip_severity = "warn" if outcome(ep) == "delivered" else "error"
    for kind in ("slip", "drop"):
        hits = events(ep, kind)
        if hits:
            found[kind] = Finding(kind, hits[0][0], hits[-1][0],
                                  slip_severity if kind == "slip" else "error",
                                  f"{kind} reported by the simulator", {"n_events": len(hits),
                                  "detail": hits[0][2].detail})
    start_ev = events(ep, "release_constraint")
    start = start_ev[0][1] if start_ev else None
    end = None
    for _, t_phase, phase in phase_at(ep):
        if phase in ("release", "done") and start is not None and t_phase > start:
            end = t_phase
            break
    forces = channel(ep, schema.CONTACT_FORCES)
    # a truncated log without the robot's release does not say when holding ended: its
    # contact losses (the release itself, maybe) are not judged
    judged = end is not None or not ep.truncated
    if judged and start is not None and forces is not None and len(forces.frames):
        t = np.asarray(forces.times_ns)
        held = (t >= start) & (t < (end if end is not None else t[-1] + 1))
        lost = held & (column(forces, "container_n") < th.lost_contact_n)
        last_held = int(np.flatnonzero(held)[-1]) if held.any() else -1
        for a, b in runs(lost):
            span_ns = int(t[min(b + 1, len(t) - 1)]) - int(t[a])
            if span_ns < th.min_lost_s * schema.NS_PER_S:
                continue
            to_end = b >= last_held
            kind = "drop" if to_end else "slip"
            ev = {"from_measurements": schema.CONTACT_FORCES.path,
                  "lost_s": span_ns / schema.NS_PER_S}
            severity = slip_severity if kind == "slip" else "error"
            if kind in found:
                found[kind] = Finding(kind, min(found[kind].frame_start, int(forces.frames[a])),
                                      max(found[kind].frame_end, int(forces.frames[b])),
                                      severity, found[kind].summary,
                                      {**found[kind].evidence, **ev})
            else:
                found[kind] = Finding(
                    kind, int(forces.frames[a]), int(forces.frames[b]), severity,
                    f"container contact lost for {span_ns / 1e9:.2f} s while held", ev)
    if outcome(ep) == "dropped" and "drop" not in found:
        f = last_frame(ep)
        found["drop"] = Finding("drop", f, f, "error", "outcome: dropped", {"outcome": "dropped"})
    slip, drop = found.get("slip"), found.get("drop")
    if slip is not None and drop is not None and (
            slip.frame_end >= drop.frame_start - th.merge_gap_frames):
        # the container slipping on its way out of the gripper is the drop, not a second failure
        del found["slip"]
        found["drop"] = dataclasses.replace(drop, frame_start=min(drop.frame_start,
                                                                  slip.frame_start),
                                            evidence={**drop.evidence, "slip_before": True})
    return sorted(found.values(), key=lambda x: x.frame_start)


def detect_delivery_failure(ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """Tip-over (tilt ≥ φ) or miss (distance ≥ η) at delivery, from DELIVERY and the outcome
    (nothing when the container was dropped: it was never delivered)."""
    params = ep.metadata.get("parameters", {}) if isinstance(ep.metadata, dict) else {}
    # the log's scoring parameters, else the paper's (replay.scoring.DEFAULTS)
    eta = float(params.get("eta_m", DEFAULTS.eta_m)) if isinstance(params, dict) else DEFAULTS.eta_m
    phi = (float(params.get("phi_rad", DEFAULTS.phi_rad)) if isinstance(params, dict)
           else DEFAULTS.phi_rad)  # fmt: skip
    findings: list[Finding] = []
    delivery = channel(ep, schema.DELIVERY)
    result = outcome(ep)
    if result == "dropped" or events(ep, "drop"):
        return []  # dropped, never delivered: where it lies is the drop's consequence
    if delivery is not None and len(delivery.frames):
        dist, tilt = (float(x) for x in np.asarray(delivery.values, np.float64)[-1])
        f = int(delivery.frames[-1])
        ev = {"distance_m": dist, "tilt_rad": tilt, "eta_m": eta, "phi_rad": phi}
        if not math.isnan(tilt) and tilt >= phi:
            findings.append(Finding("tip_over", f, f, "error",
                                    f"container tilted {math.degrees(tilt):.0f} deg at delivery "
                                    f"(limit {math.degrees(phi):.0f})", ev))
        if not math.isnan(dist) and dist >= eta:
            findings.append(Finding("missed_delivery", f, f, "error",
                                    f"released {dist:.3f} m from the target (limit {eta} m)", ev))
    kinds = {x.kind for x in findings}
    f = last_frame(ep)
    if result == "tipped_over" and "tip_over" not in kinds:
        findings.append(Finding("tip_over", f, f, "error", "outcome: tipped over", {}))
    if result == "missed" and "missed_delivery" not in kinds:
        findings.append(Finding("missed_delivery", f, f, "error", "outcome: missed", {}))
    return findings


def _links_involved(ep: Episode, first: int, last: int, column: int) -> dict[str, float]:
    """Peak force (N) per robot link between frames ``first``..``last``: ``column`` 0 tables,
    1 hands (from ROBOT_LINK_CONTACT_FORCES; {} when the log lacks it)."""
    per_link = channel(ep, schema.ROBOT_LINK_CONTACT_FORCES)
    names = list(schema.ROBOT_LINK_NAMES)
    if per_link is None or not len(per_link.frames):
        return {}
    frames = np.asarray(per_link.frames)
    rows = [np.asarray(v, np.float64) for v, f in zip(per_link.values, frames, strict=True)
            if first <= f <= last]
    n = len(names)
    rows = [r for r in rows if r.size == 2 * n]
    if not rows:
        return {}
    peak = np.max(np.stack(rows)[:, column * n:(column + 1) * n], axis=0)
    return {names[i]: float(peak[i]) for i in np.argsort(-peak) if peak[i] > 0}


def detect_robot_collision(ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """Robot links pressing on the tables or the person's hands (CONTACT_FORCES ``table_n``,
    ``left_hand_n``, ``right_hand_n``; the links from ROBOT_LINK_CONTACT_FORCES).

    A run of frames with a table force above ``th.robot_contact_n`` is a collision, an error
    when it reaches ``th.robot_press_n`` (a real arm would stop or break something), else a
    warning; a hand force above ``th.hand_collision_n`` is always an error (the robot hit
    the person). Runs closer than ``th.merge_gap_frames`` are one finding.
    """
    forces = channel(ep, schema.CONTACT_FORCES)
    if forces is None or not len(forces.frames):
        return []
    frames = np.asarray(forces.frames)
    findings: list[Finding] = []
    hand_n = np.fmax(column(forces, "left_hand_n"), column(forces, "right_hand_n"))
    for what, force, limit, link_column in (
            ("table", column(forces, "table_n"), th.robot_contact_n, 0),
            ("hand", hand_n, th.hand_collision_n, 1)):
        hit = np.nan_to_num(force) > limit
        if not hit.any():
            continue
        idx = np.flatnonzero(hit)
        groups = merge_close([(int(frames[i]), int(frames[i])) for i in idx], th.merge_gap_frames)
        for start, end in groups:
            inside = (frames >= start) & (frames <= end)
            peak = float(np.nanmax(force[inside]))
            peak_frame = int(frames[inside][int(np.nanargmax(force[inside]))])
            links = _links_involved(ep, start, end, link_column)
            severity = "error" if what == "hand" or peak >= th.robot_press_n else "warn"
            named = ", ".join(list(links)[:3]) or "links not logged"
            target = "a table" if what == "table" else "the person's hand"
            findings.append(Finding(
                "robot_collision", start, end, severity,
                f"robot pressed on {target} with up to {peak:.1f} N at frame {peak_frame} "
                f"({named})",
                {"with": "table" if what == "table" else "hands", "peak_force_n": peak,
                 "peak_frame": peak_frame, "limit_n": limit, "links": links,
                 "n_frames": int(np.unique(frames[inside & hit]).size),
                 "source": schema.CONTACT_FORCES.path},
            ))
    return findings


Detector = Callable[[Episode, Thresholds], list[Finding]]

DETECTORS: dict[str, Detector] = {
    "target_switching": detect_target_switching,
    "wrong_object": detect_wrong_object,
    "hand_pose": detect_hand_pose_failures,
    "no_safe_region": detect_no_safe_region,
    "not_executed": detect_not_executed,
    "arm_cannot_follow": detect_arm_cannot_follow,
    "robot_collision": detect_robot_collision,
    "slip_or_drop": detect_slip_or_drop,
    "delivery": detect_delivery_failure,
    "perception_sim_mismatch": detect_perception_sim_mismatch,
}
"""Every detector by name, in reporting order."""


NOT_READ: frozenset[str] = frozenset(
    e.path for e in (
        schema.ROBOT_JOINTS, schema.ROBOT_LINKS, schema.ROBOT_LINK_GEOMETRY, schema.GRIPPER,
        schema.SIM_CONTAINER_MESH, schema.SIM_TABLES, schema.SIM_PERSON,
        schema.SAFE_REGION_POINTS, schema.SIM_INPUT_CONTAINER_POSE, schema.SIM_INPUT_SHAPE,
        schema.SIM_INPUT_PROFILE, schema.SIM_INPUT_PROPERTIES, schema.SIM_INPUT_CONFIG,
        schema.SIM_INPUT_SOURCE,
        *(schema.entity(schema.SIM_INPUT_HAND_KEYPOINTS, side=s) for s in schema.SIDES),
    )
)  # fmt: skip
"""Run-log entities no detector reads (the viewers' 3D scene, the joint angles and the
simulator's inputs): a reader that only diagnoses may leave them out
(``read_episode(..., exclude=NOT_READ)``: a third of a run log's decoding); the findings
are the same (tested on the goldens and the diagnosis corpus)."""


def diagnosable(ep: Episode) -> bool:
    """Whether the detectors have anything to read in ``ep``: a run (``sim/phase``) or a
    perception (its container centroid or either hand); a recording's ground-truth log has
    neither, and "no findings" would say nothing of it."""
    paths = [schema.PHASE.path, schema.CONTAINER_CENTROID.path,
             *(schema.entity(schema.HAND_KEYPOINTS, side=s).path for s in schema.SIDES)]
    return any(len(ep.channels[p]) for p in paths if p in ep.channels)


def diagnose(ep: Episode, th: Thresholds = DEFAULT_THRESHOLDS) -> list[Finding]:
    """All findings of every detector, sorted by first frame then kind."""
    found = [f for detector in DETECTORS.values() for f in detector(ep, th)]
    return sorted(found, key=lambda f: (f.frame_start, f.kind))
