"""One simulated handover episode: replay the person, grasp, hold, deliver, measure, log.

The runner is thin glue: the science is in pure functions (``sim.safe_region``,
``sim.person``, ``replay.episode_scores``); this module steps PyBullet through
the phases of ``schema.PHASES`` and logs every raw measurement through a
:class:`replay.log.RunLog` (``formats=()`` for logging off).

Phases: *approach* (from the handover start frame: to a pre-grasp point
``standoff_m`` in front of the target towards the robot, then in to the
target; no region → hold ``hold_standoff_m`` in front of the container) →
*grasp* (trigger within 1 cm; close to the estimated width at g_z minus
``tighter_m`` with the effort of the inverse force model, ``close_steps``;
then the container may touch the tables and the person's constraint is
released; immediate force measured) → *hold* (``hold_steps``, force measured
again, slip check) → *deliver* (lift, above the target, down) → *release*
(open, retreat, settle) → *done* (α, β measured, scores).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from replay import schema
from replay.carry import ParentLog
from replay.episode_scores import Measurements, scores_from_measurements
from replay.errors import InputError
from replay.estimates import Estimates
from replay.log import RunLog
from replay.scoring import grasp_force_n
from sim import robot_model as rm
from sim.approach import GRIPPER_CLEARANCE_M, approach_target
from sim.container_body import (
    ContainerBody,
    band_radius_profile,
    convex_parts,
    create_container_body,
    mesh_from_points,
    profile_from_points,
)  # fmt: skip
from sim.controller import tcp_velocity, turn_towards, upright_rotation
from sim.effort import FORCE_PER_EFFORT_N, EffortModel, load_effort_model
from sim.episode_log import EpisodeLog, FrameLogger, PrefixLog, log_inputs
from sim.episode_state import EpisodeConfig, EpisodeResult, State, config_record
from sim.hand_body import HandBody, bone_poses, palm_poses
from sim.person import PersonTrack, person_track
from sim.portable_linalg import matmul
from sim.scene import (
    G_CONTAINER,
    G_HAND,
    G_ROBOT,
    TOOL_ROTATION,
    Scene,
    SceneConfig,
    build_scene,
    table_boxes,
)  # fmt: skip

FloatArray = NDArray[np.float64]
__all__ = ["BranchPoint", "EpisodeConfig", "EpisodeResult", "run_episode"]
SPF = schema.STEPS_PER_FRAME


@dataclasses.dataclass(frozen=True)
class BranchPoint:
    """Where a what-if branch leaves its parent run: from video frame ``frame`` on, the
    episode runs with ``config``. With the ``parent`` log read back, the frames before
    ``frame`` are re-run without logging (:class:`sim.episode_log.PrefixLog`) and the
    parent's own rows of them are carried into the log instead (``replay.carry``): the
    prefix's physics and control are the parent's, at a fraction of the cost. Without it
    the prefix is measured and logged like any run."""

    frame: int
    config: EpisodeConfig
    parent: ParentLog | None = None


def _finish(
    log: RunLog, st: State, est: Estimates, true_mass_kg: float, cfg: EpisodeConfig
) -> EpisodeResult:
    executed = st.outcome in ("delivered", "dropped", "tipped_over", "missed")
    meas = Measurements(
        estimated_mass_kg=float(est.mass_kg),
        true_mass_kg=float(true_mass_kg),
        measured_force_n=st.measured_force_n,
        min_hand_distance_m=(st.min_hand_distance_m if math.isfinite(st.min_hand_distance_m)
                             else math.nan),
        grasp_hand_distance_m=st.grasp_hand_distance_m,
        delivery_distance_m=st.delivery_distance_m,
        delivery_tilt_rad=st.delivery_tilt_rad,
        executed=executed,
    )
    result = scores_from_measurements(meas, cfg.score_params)
    scores = {k: float(v) for k, v in dataclasses.asdict(result).items()}
    log.log(schema.DELIVERY, [st.delivery_distance_m, st.delivery_tilt_rad], step=st.step)
    log.log(schema.SCORES, result.as_array(), step=st.step)
    log.log(schema.OUTCOME, st.outcome, step=st.step)
    if st.outcome == "not_executed" and st.ik_blocked_grasp:
        st.reason = (f"the arm could not follow the approach path "
                     f"(IK residual up to {st.ik_worst_m * 100:.1f} cm)")
    if st.reason:
        log.event("outcome", step=st.step, outcome=st.outcome, reason=st.reason)
    else:
        log.event("outcome", step=st.step, outcome=st.outcome)
    st.events.append("outcome")
    return EpisodeResult(st.outcome, meas, scores, st.step, tuple(st.events), st.reason)


def run_episode(
    est: Estimates, true_mass_kg: float, cfg: EpisodeConfig, log: RunLog,
    branch: BranchPoint | None = None,
    config_changes: tuple[tuple[int, EpisodeConfig], ...] = (),
) -> EpisodeResult:  # fmt: skip
    """Simulate one handover from ``est`` with a container of true mass ``true_mass_kg`` (kg),
    logging to ``log``. Bad estimates end in a named outcome, never an exception.
    ``branch`` (:class:`BranchPoint`) runs a what-if branch of a logged run;
    ``config_changes``: (video frame, configuration in effect from it on) — a logged
    branch's own, when it is simulated again. Every change is logged with the inputs."""
    st = State()
    elog: EpisodeLog = log
    if branch is not None and branch.parent is not None:
        elog = PrefixLog(log, branch.parent, branch.frame)  # the prefix: counted, carried
    switches = dict(config_changes)
    if branch is not None:
        switches[branch.frame] = branch.config
    log_inputs(elog, est, config_record(cfg), _effective_changes(cfg, switches))
    log.log_static(schema.MASSES, [float(est.mass_kg), float(true_mass_kg)])
    log.log_static(
        schema.ROBOT_LINK_GEOMETRY,
        {"links": [dataclasses.asdict(b) for b in rm.link_boxes()],
         "frames": "ROBOT_LINKS rows are link frames; draw each box at pose * offset_m"},
    )
    log.log_static(schema.SIM_TABLES, table_boxes())
    track = person_track(est, cfg.hold_after_end_s)
    problem = _invalid_reason(est, track, true_mass_kg)
    mesh = None
    if not problem:
        try:
            mesh = mesh_from_points(est.shape_points_m)
        except InputError as exc:
            problem = str(exc)
    if problem or mesh is None:
        if isinstance(elog, PrefixLog):
            elog.go_live()
        log.event("error", step=0, level="error", message=problem)
        st.events.append("error")
        st.outcome = "invalid_estimates"
        st.reason = problem
        return _finish(log, st, est, true_mass_kg, cfg)
    log.log_static(schema.SIM_CONTAINER_MESH, schema.Mesh(mesh.vertices, mesh.faces))
    scene = build_scene(SceneConfig(solver_iterations=cfg.solver_iterations), cfg.cache_dir)
    try:
        return _simulate(scene, est, track, mesh, true_mass_kg, cfg, log, elog, st, branch,
                         dict(config_changes))
    finally:
        scene.close()


def _effective_changes(cfg: EpisodeConfig, switches: dict[int, EpisodeConfig]
                       ) -> tuple[tuple[int, dict[str, object]], ...]:  # fmt: skip
    """The rows of SIM_INPUT_CONFIG_CHANGE: each switch that changes the configuration in
    effect, (frame, its record), in frame order."""
    out: list[tuple[int, dict[str, object]]] = []
    current = cfg
    for frame in sorted(switches):
        if switches[frame] != current:
            current = switches[frame]
            out.append((int(frame), config_record(current)))
    return tuple(out)


def _invalid_reason(est: Estimates, track: PersonTrack, true_mass_kg: float) -> str:
    if not track.usable:
        return "estimates: no frame with a valid container centroid"
    if not (math.isfinite(est.mass_kg) and est.mass_kg > 0):
        return f"estimates: mass {est.mass_kg} is not a positive number"
    if not (math.isfinite(true_mass_kg) and true_mass_kg > 0):
        return f"true mass {true_mass_kg} is not a positive number"
    if not math.isfinite(est.width_max_m):
        return "estimates: no container width"
    return ""


def _simulate(
    scene: Scene, est: Estimates, track: PersonTrack, mesh: object, true_mass_kg: float,
    cfg: EpisodeConfig, log: RunLog, elog: EpisodeLog, st: State,
    branch: BranchPoint | None = None, switches: dict[int, EpisodeConfig] | None = None,
) -> EpisodeResult:  # fmt: skip
    client = scene.client
    parts = convex_parts(mesh, cfg.cache_dir)  # type: ignore[arg-type]
    body = create_container_body(
        client, parts, true_mass_kg, track.centroid_m[0], track.orientation_xyzw[0]
    )
    scene.container = body.body_id
    st.grip_profile_m = band_radius_profile(parts, rm.PAD_HEIGHT_M)
    st.base_radius_m = float(profile_from_points(est.shape_points_m)[0, 1])
    com_height = float(body.com_m[2]) - float(np.min(est.shape_points_m[:, 2]))
    st.tip_angle_rad = math.atan2(st.base_radius_m, max(com_height, 1e-6))
    p.setCollisionFilterGroupMask(body.body_id, -1, G_CONTAINER, G_ROBOT, physicsClientId=client)
    com0 = body.com_position(track.centroid_m[0], track.orientation_xyzw[0])
    cons = p.createConstraint(
        body.body_id, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], com0.tolist(),
        childFrameOrientation=list(track.orientation_xyzw[0]), physicsClientId=client,
    )  # fmt: skip
    p.changeConstraint(cons, maxForce=cfg.container_constraint_n, physicsClientId=client)
    hands: list[HandBody | None] = []
    for side in range(2):
        kp = track.hands_m[:, side]
        ok = np.all(np.isfinite(kp.reshape(kp.shape[0], -1)), axis=1)
        if ok.any():
            hands.append(HandBody.build(client, kp[int(np.argmax(ok))], collision_group=G_HAND,
                                        collision_mask=G_ROBOT, visual=False))  # fmt: skip
        else:
            hands.append(None)
    bones = [bone_poses(track.hands_m[:, side])[:2] for side in range(2)]  # every frame at once
    palms = [palm_poses(track.hands_m[:, side]) for side in range(2)]
    model = load_effort_model(cfg.effort_model_path)
    flog = FrameLogger(elog, scene, body, hands, model, true_mass_kg)
    q_cmd = scene.joint_angles()
    base = np.asarray(scene.config.robot_base_m)
    shoulder = base + [0.0, 0.0, rm.UR5_DH[0][0]]
    q_min_bottom = float(np.min(est.shape_points_m[:, 2]))
    dt_frame = 1.0 / schema.FRAME_RATE_HZ
    frame = 0
    budget_s = cfg.deliver_timeout_s + 4 * cfg.settle_s + 3
    max_frames = track.n_frames + int(budget_s * schema.FRAME_RATE_HZ)
    flog.phase(st.step, st.phase)
    while frame < max_frames and st.phase != "done":
        if switches and frame in switches:
            cfg = switches[frame]
        if branch is not None and frame == branch.frame:
            cfg = branch.config
            if isinstance(elog, PrefixLog) and elog.quiet:
                # the state reached must be the parent's (else its rows cannot be carried)
                elog.check_state(schema.ROBOT_JOINTS, scene.joint_angles())
                elog.check_state(schema.SIM_CONTAINER_POSE, np.concatenate(body.centroid_pose()))
                elog.go_live()
        pf = min(frame, track.n_frames - 1)
        t, quat = track.centroid_m[pf], track.orientation_xyzw[pf]
        if st.phase == "approach":
            p.changeConstraint(
                cons, body.com_position(t, quat).tolist(), list(quat),
                maxForce=cfg.container_constraint_n, physicsClientId=client,
            )  # fmt: skip
        for side, hand in enumerate(hands):
            if hand is not None:
                hand.pose(track.hands_m[pf, side], (bones[side][0][pf], bones[side][1][pf]),
                          (palms[side][0][pf], palms[side][1][pf], palms[side][2][pf]))
        flog.log_hands(frame, track.hands_m[pf])
        tcp, _ = scene.tcp_pose()
        target = tcp
        setting_down = False
        if st.phase == "approach":
            if frame >= track.n_frames:
                st.outcome = "not_executed"
                break
            target = approach_target(st, cfg, est, track, pf, t, base, shoulder, tcp, flog, frame)
            if st.outcome:
                break
        elif st.phase == "deliver":
            target = _deliver_target(st, tcp)
            setting_down = len(st.waypoints) == 1
        elif st.phase == "release":
            target = st.waypoints[0] if st.waypoints else tcp
        q_next = q_cmd
        if st.phase in ("approach", "deliver", "release"):
            slow = st.phase == "deliver" and setting_down
            st.velocity_m_s = tcp_velocity(
                target, tcp, st.velocity_m_s, gain=cfg.gain,
                max_speed_m_s=min(cfg.max_speed_m_s, PLACE_SPEED_M_S) if slow
                else cfg.max_speed_m_s,
                max_accel_m_s2=cfg.max_accel_m_s2, dt_s=dt_frame)  # fmt: skip
            goal_rot = st.tool_rotation_goal
            # the held container turned upright on the way, once out of the person's hand
            turning = goal_rot is not None and st.phase == "deliver" and len(st.waypoints) <= 3
            if goal_rot is not None and turning:
                st.tool_rotation = turn_towards(
                    TOOL_ROTATION if st.tool_rotation is None else st.tool_rotation,
                    goal_rot, TOOL_TURN_RAD_S * dt_frame)  # fmt: skip
            if float(np.linalg.norm(st.velocity_m_s)) > 1e-6 or turning:
                q_next, residual = scene.ik_with_residual(
                    tcp + st.velocity_m_s * dt_frame, q_cmd,
                    None if st.tool_rotation_goal is None else st.tool_rotation)  # fmt: skip
                _watch_ik(st, flog, residual)
        else:
            st.velocity_m_s = np.zeros(3)
        qdot = ((q_next - q_cmd) / dt_frame).tolist()
        # the frame's SPF joint targets at once (element for element the per-step formula)
        ramp = (q_cmd + (q_next - q_cmd) * _RAMP / SPF).tolist()
        for k in range(SPF):
            scene.command_arm(ramp[k], qdot)
            _physics_step(st, scene, cfg, est, body, model, cons, flog, tcp, q_min_bottom)
        q_cmd = q_next
        frame += 1
        _after_frame(st, scene, cfg, body, flog, frame, q_min_bottom)
        if st.contact_stop:  # pressing on the table: command where the arm is, not deeper
            q_cmd, st.contact_stop = scene.joint_angles(), False
            st.velocity_m_s = np.zeros(3)
    if isinstance(elog, PrefixLog):
        elog.go_live()  # the run ended before the branch point (not for a branch of this run)
    if st.phase not in ("approach", "done") and math.isnan(st.delivery_distance_m):
        # ran out of time after the grasp: measure where the container is now
        _measure_delivery(st, scene, cfg, body, flog, q_min_bottom)
    if not st.outcome:
        st.outcome = "not_executed" if st.phase == "approach" else "missed"
    flog.frame_state(st.step, force=True)
    if st.phase != "done":
        flog.phase(st.step, "done")
    st.min_hand_distance_m = min(st.min_hand_distance_m, flog.min_hand_distance_m)
    return _finish(log, st, est, true_mass_kg, cfg)


_RAMP = np.arange(1, SPF + 1, dtype=np.float64)[:, None]  # step k of a frame: (k + 1)

PLACE_PRESS_M = 0.003
"""The descent aims the container's bottom this far below the delivery target: it ends when
the table carries the container (:data:`PLACED_WEIGHT_FRACTION`), never in mid-air, m."""
HOVER_M = 0.015
"""The tool stops this far above where it sets the container down, over the target, m."""
HOVER_TOLERANCE_M = 0.003
HOVER_SPEED_M_S = 0.02
"""It goes down from there once this close (m) and this slow (m/s): settled over the target."""
PLACE_SPEED_M_S = 0.05
"""Speed limit of the last descent onto the table, m/s."""
PLACED_WEIGHT_FRACTION = 0.25
"""The table carries this fraction of the container's estimated weight: placed, let go."""
TABLE_STOP_N = 5.0
"""A robot–table contact force that ends the descent at once (release where it is), N."""
TOOL_TURN_RAD_S = 0.5
"""How fast the tool turns a held, tilted container upright on the way to the target, rad/s."""
KEEP_TIP_FRACTION = 0.5
"""Tilt a container may be set down with, as a fraction of its tip angle (atan of its base
radius over its centre of mass's height): it rocks back onto its base when let go."""
"""How fast the tool turns a held, tilted container upright on the way to the target, rad/s."""
RETREAT_M = 0.12
"""After letting go, the tool backs out this far along its approach axis (and 3 cm up), m."""

IK_RESIDUAL_WARN_M = 0.01
"""An IK solution leaving the TCP this far from the commanded point: the arm cannot follow."""
IK_STREAK_FRAMES = 5


def _watch_ik(st: State, flog: FrameLogger, residual_m: float) -> None:
    """Count frames the arm cannot follow the commanded path; log ``ik_residual`` (warn) when
    that lasts :data:`IK_STREAK_FRAMES` frames (once per streak)."""
    st.ik_worst_m = max(st.ik_worst_m, residual_m)
    if residual_m <= IK_RESIDUAL_WARN_M:
        st.ik_bad_frames = 0
        return
    st.ik_bad_frames += 1
    if st.ik_bad_frames == IK_STREAK_FRAMES:
        toward_goal = st.phase == "approach" and st.goal_m is not None
        flog.log.event("ik_residual", step=st.step, level="warn", residual_m=residual_m,
                       phase=st.phase, toward_grasp=toward_goal)  # fmt: skip
        st.events.append("ik_residual")
        st.ik_blocked_grasp |= toward_goal


def _physics_step(
    st: State, scene: Scene, cfg: EpisodeConfig, est: Estimates, body: ContainerBody,
    model: EffortModel, cons: int, flog: FrameLogger, tcp: FloatArray, q_bottom: float,
) -> None:  # fmt: skip
    if st.phase in ("grasp", "hold"):
        scene.command_gripper(st.commanded_width_m, FORCE_PER_EFFORT_N * st.effort)
    scene.step()
    st.step += 1
    if st.phase == "grasp":
        flog.step_forces(st.step, st.commanded_width_m, st.effort)
        if st.step - flog.phase_step >= cfg.close_steps:
            scene.enable_container_table()
            p.removeConstraint(cons, physicsClientId=scene.client)
            immediate = scene.normal_force(scene.container)
            flog.log.event("release_constraint", step=st.step, immediate_force_n=immediate)
            st.events.append("release_constraint")
            st.container_in_tcp_m = _relative(scene, body)
            st.phase = "hold"
            flog.phase(st.step, "hold")
    elif st.phase == "hold":
        flog.step_forces(st.step, st.commanded_width_m, st.effort)
        if st.step - flog.phase_step >= cfg.hold_steps:
            st.measured_force_n = scene.normal_force(scene.container)
            required = float(grasp_force_n(flog.true_mass_kg))
            flog.log.log(schema.GRASP_FORCES,
                         [st.predicted_force_n, required, st.measured_force_n, st.effort],
                         step=st.step)  # fmt: skip
            _check_slip(st, scene, body, flog)
            if not st.dropped:
                _plan_delivery(st, scene, body, flog, q_bottom)
                st.placed_force_n = (PLACED_WEIGHT_FRACTION * float(est.mass_kg)
                                     * scene.config.gravity_m_s2)  # fmt: skip
                st.phase = "deliver"
                flog.phase(st.step, "deliver")


def _plan_delivery(
    st: State, scene: Scene, body: ContainerBody, flog: FrameLogger, q_bottom: float
) -> None:  # fmt: skip
    """Waypoints of the delivery and the tool orientation it ends in: the held container
    turned upright — the tool turned with it about the TCP — or, where the wrist would then
    reach below the container (a grasp near its bottom), pitched back by up to half its tip
    angle (it rocks onto its base when let go) so the wrist rises and it is let go lowest;
    its bottom's centre over the target, then set down on the table. The tool's links stay
    1 cm above the table top (if they must reach lower, it is let go from that height)."""
    tcp_now, q_tool = scene.tcp_pose()
    centroid, quat = body.centroid_pose()
    axis = _rot_z(quat)
    bottom = centroid + axis * q_bottom
    keep = KEEP_TIP_FRACTION * st.tip_angle_rad
    best: tuple[float, float, FloatArray, FloatArray, float] | None = None
    for pitch in np.linspace(0.0, keep, 5):  # top towards the person: the wrist goes up
        turn = matmul(_about_x(float(pitch)), upright_rotation(axis))
        offset = matmul(turn, tcp_now - bottom)  # the TCP from the bottom's centre, turned
        rim_drop = st.base_radius_m * math.sin(float(pitch))
        lowest = float(tcp_now[2]) - float(offset[2]) - rim_drop  # the container's, turned
        lift = max(-PLACE_PRESS_M, lowest - flog.tool_lowest_z(turn, tcp_now)
                   + GRIPPER_CLEARANCE_M)  # fmt: skip
        drop = max(0.0, lift - rim_drop)  # of the container's lowest point when let go
        if best is None or drop < best[0] - 1e-4:
            best = (drop, lift, turn, offset, float(pitch))
    assert best is not None
    _, lift, turn, offset, _ = best
    tgt = np.asarray(scene.config.delivery_target_m) + offset + [0, 0, lift]
    # out of the person's hand along the tool axis first, then up and over
    back = tcp_now + np.array([0.0, 0.12, 0.0])
    st.waypoints = [back, back + [0, 0, 0.08], tgt + [0, 0, 0.10], tgt + [0, 0, HOVER_M], tgt]
    tool = np.array(p.getMatrixFromQuaternion(list(q_tool))).reshape(3, 3)
    st.tool_rotation = TOOL_ROTATION.copy()
    st.tool_rotation_goal = matmul(turn, tool)


def _about_x(angle_rad: float) -> FloatArray:
    """Rotation (3×3) by ``angle_rad`` about world x (the pads' closing axis)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(q: FloatArray) -> FloatArray:
    return np.array(p.getMatrixFromQuaternion(list(q))).reshape(3, 3)[:, 2]


def _relative(scene: Scene, body: ContainerBody) -> FloatArray:
    tcp, q = scene.tcp_pose()
    centroid, _ = body.centroid_pose()
    rot = np.array(p.getMatrixFromQuaternion(list(q))).reshape(3, 3)
    return matmul(rot.T, centroid - tcp)


def _check_slip(st: State, scene: Scene, body: ContainerBody, flog: FrameLogger) -> None:
    if st.container_in_tcp_m is None or st.dropped:
        return
    moved = float(np.linalg.norm(_relative(scene, body) - st.container_in_tcp_m))
    contacts = scene.finger_contacts()
    st.no_contact_frames = st.no_contact_frames + 1 if contacts == 0 else 0
    if moved > 0.01 and not st.slipped:
        st.slipped = True
        flog.log.event("slip", step=st.step, level="warn", displacement_m=moved)
        st.events.append("slip")
    if moved > 0.05 or st.no_contact_frames >= 5:
        st.dropped = True
        flog.log.event("drop", step=st.step, level="error", displacement_m=moved)
        st.events.append("drop")
        st.outcome = "dropped"
        st.phase = "release"
        st.waypoints = []
        flog.phase(st.step, "release")


def _deliver_target(st: State, tcp: FloatArray) -> FloatArray:
    while st.waypoints:
        wp = st.waypoints[0]
        hover = len(st.waypoints) == 2  # settle over the target before setting down
        tol = HOVER_TOLERANCE_M if hover else 0.015
        if float(np.linalg.norm(tcp - wp)) > tol or (
                hover and float(np.linalg.norm(st.velocity_m_s)) > HOVER_SPEED_M_S):
            return wp
        if len(st.waypoints) == 1:
            break
        st.waypoints.pop(0)
    return st.waypoints[0] if st.waypoints else tcp


def _after_frame(
    st: State, scene: Scene, cfg: EpisodeConfig, body: ContainerBody, flog: FrameLogger,
    frame: int, q_bottom: float,
) -> None:  # fmt: skip
    flog.frame_state(st.step)
    if flog.hand_force_now_n > 0 and not st.hand_touched:
        st.hand_touched = True
        flog.log.event("hand_contact", step=st.step, level="warn", force_n=flog.hand_force_now_n)
        st.events.append("hand_contact")
    st.phase_frames += 1
    prev = st.prev_tcp_m
    st.prev_tcp_m = scene.tcp_pose()[0]
    if st.phase == "deliver":
        _check_slip(st, scene, body, flog)
        tcp, _ = scene.tcp_pose()
        near = len(st.waypoints) == 1 and np.linalg.norm(tcp - st.waypoints[0]) < 0.015
        still = float(np.linalg.norm(tcp - prev)) < 0.0005
        last = len(st.waypoints) == 1
        touching = last and flog.table_force_now_n > TABLE_STOP_N
        carried = scene.container_table_force() if last else 0.0
        placed = last and carried > 0.0 and carried >= st.placed_force_n
        st.contact_stop = touching or placed  # stop descending (the loop holds the arm here)
        done_moving = (near and still) or touching or placed
        timeout = (st.step - flog.phase_step) > cfg.deliver_timeout_s * schema.PHYSICS_RATE_HZ
        if st.phase == "deliver" and (done_moving or timeout):
            scene.command_gripper(rm.GRIPPER_STROKE_M, 20.0)
            flog.commanded_width_m = rm.GRIPPER_STROKE_M
            st.waypoints = []
            st.phase = "release"
            flog.phase(st.step, "release")
    elif st.phase == "release":
        scene.command_gripper(rm.GRIPPER_STROKE_M, 20.0)
        if len(st.waypoints) > 1 and np.linalg.norm(scene.tcp_pose()[0] - st.waypoints[0]) < 0.015:
            st.waypoints.pop(0)
        if not st.waypoints and (st.step - flog.phase_step) >= cfg.open_s * schema.PHYSICS_RATE_HZ:
            # back out along the tool axis (towards the robot), then up: pads sliding off the
            # container level, never lifting one still touching them
            tcp, q_tool = scene.tcp_pose()
            approach = np.array(p.getMatrixFromQuaternion(list(q_tool))).reshape(3, 3)[:, 2]
            back = tcp - RETREAT_M * approach
            st.waypoints = [back, back + np.array([0.0, 0.0, 0.03])]
        if (st.step - flog.phase_step) >= (cfg.settle_s + 1.0) * schema.PHYSICS_RATE_HZ:
            _measure_delivery(st, scene, cfg, body, flog, q_bottom)


def _measure_delivery(
    st: State, scene: Scene, cfg: EpisodeConfig, body: ContainerBody, flog: FrameLogger,
    q_bottom: float,
) -> None:  # fmt: skip
    centroid, quat = body.centroid_pose()
    zaxis = _rot_z(quat)
    bottom = centroid + zaxis * q_bottom
    target = np.asarray(scene.config.delivery_target_m)
    st.delivery_distance_m = float(np.linalg.norm(bottom - target))
    st.delivery_tilt_rad = float(math.acos(max(-1.0, min(1.0, float(zaxis[2])))))
    prm = cfg.score_params
    if not st.outcome:
        if st.delivery_tilt_rad >= prm.phi_rad:
            st.outcome = "tipped_over"
            flog.log.event("tip_over", step=st.step, level="error", tilt_rad=st.delivery_tilt_rad)
            st.events.append("tip_over")
        elif st.delivery_distance_m >= prm.eta_m:
            st.outcome = "missed"
        else:
            st.outcome = "delivered"
            flog.log.event("delivered", step=st.step, distance_m=st.delivery_distance_m,
                           tilt_rad=st.delivery_tilt_rad)
            st.events.append("delivered")
    st.phase = "done"
    flog.phase(st.step, "done")
