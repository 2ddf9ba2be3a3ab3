"""Logging of an episode's raw measurements (the thin I/O side of ``sim.episode``).

Per frame (on the ``sim_time`` timeline at the frame's last physics step):
joint angles, link frame poses (ROBOT_LINK_GEOMETRY gives each link's box: half
sizes and the box centre's offset in the link frame), gripper
width/command/effort, contact normal forces, closest robot–hand distances,
the container pose; per frame on the ``frame`` timeline: the keypoints the
hands are posed from with the person's body around them (sim.person_body) and the safe
region's points (both only when they change:
held poses are not repeated), and, while approaching, the region's interval and
the target every frame.
During grasp and hold the forces and gripper are logged every physics step.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from replay import schema
from replay.carry import ParentLog, carry_rows
from replay.estimates import Estimates
from replay.log import RunLog
from sim import robot_model as rm
from sim.container_body import ContainerBody
from sim.effort import EffortModel
from sim.hand_body import HandBody, same_values
from sim.person_body import body_boxes
from sim.portable_linalg import matmul
from sim.safe_region import SafeRegion
from sim.scene import CLOSEST_QUERY_M, Scene

FloatArray = NDArray[np.float64]
_BOXES = rm.link_boxes()
_OFFSETS = np.array([b.offset_m for b in _BOXES], dtype=np.float64)
_HAND_KP = [schema.entity(schema.SIM_HAND_KEYPOINTS, side=s) for s in schema.SIDES]


class PrefixMismatchError(RuntimeError):
    """The prefix a branch re-ran is not its parent's (the parent was written by another
    simulator version, or is itself a branch changed before K): its rows cannot be carried."""


class PrefixLog:
    """The log of a branch while it re-runs its parent's prefix (the frames before K).

    While :attr:`quiet`, rows are counted per entity, never measured nor written (the
    :class:`FrameLogger` skips the measurements only the log needs, and reads the ones the
    run's scores need from the ``parent``'s rows, :meth:`parent_row`); :meth:`go_live`
    writes the parent's own first rows of each entity in their place
    (``replay.carry.carry_rows``), and from then on every row goes to ``log``. Static rows
    always go to ``log``. Each entity's rows must come in time order (checked): then the
    parent's first n rows are the ones the prefix would have written.
    """

    def __init__(self, log: RunLog, parent: ParentLog, frame: int) -> None:
        self.run_log = log
        self.parent = parent
        self.frame = frame  # K: the first frame the branch computes and logs itself
        self.quiet = True
        self.counts: dict[str, int] = {}
        self._last_ns: dict[str, int] = {}

    def parent_row(self, entity: schema.Entity) -> object:
        """The parent's row of ``entity`` that the prefix's next row of it would be."""
        ch = self.parent.episode.require(entity, "a branch")
        n = self.counts.get(entity.path, 0)
        if n >= len(ch):
            raise RuntimeError(f"{ch.path}: {entity.path} has {len(ch)} rows, the "
                               "branch's prefix needs more; the log is not this simulator's")
        return ch.values[n]

    def count(self, entity: schema.Entity, *, frame: int | None = None,
              step: int | None = None) -> None:  # fmt: skip
        """Count one row of ``entity`` at ``frame`` (FRAME) or physics ``step`` (SIM_TIME)."""
        path = entity.path
        t_ns = schema.frame_to_ns(int(frame)) if frame is not None else schema.step_to_ns(
            int(step or 0))
        if t_ns < self._last_ns.get(path, 0):
            raise RuntimeError(f"{path}: rows out of time order; a branch cannot carry them")
        self._last_ns[path] = t_ns
        self.counts[path] = self.counts.get(path, 0) + 1

    def check_state(self, entity: schema.Entity, value: object) -> None:
        """PrefixMismatchError unless ``value`` is, bit for bit, the parent's last row of
        ``entity`` counted so far (what the prefix would have logged last)."""
        n = self.counts.get(entity.path, 0)
        if n == 0:
            return
        ch = self.parent.episode.require(entity, "a branch")
        got = np.asarray(value, dtype=np.float64)
        want = np.asarray(ch.values[n - 1], dtype=np.float64)
        if got.shape != want.shape or got.tobytes() != want.tobytes():
            raise PrefixMismatchError(f"{ch.path}: at frame {self.frame}, {entity.path} is not the "
                                 "parent's; its prefix does not replay bit for bit")

    def log(self, entity: schema.Entity, value: object, *, frame: int | None = None,
            step: int | None = None) -> None:  # fmt: skip
        """:meth:`RunLog.log` once live; counted while quiet."""
        if self.quiet:
            self.count(entity, frame=frame, step=step)
        else:
            self.run_log.log(entity, value, frame=frame, step=step)

    def log_static(self, entity: schema.Entity, value: object) -> None:
        """:meth:`RunLog.log_static` (always written)."""
        self.run_log.log_static(entity, value)

    def event(self, name: str, *, step: int | None = None, frame: int | None = None,
              level: str = "info", **detail: object) -> None:  # fmt: skip
        """:meth:`RunLog.event` once live; counted while quiet."""
        if self.quiet:
            self.count(schema.EVENTS, step=step if step is not None else
                       int(frame or 0) * schema.STEPS_PER_FRAME)  # fmt: skip
        else:
            self.run_log.event(name, step=step, frame=frame, level=level, **detail)

    def go_live(self) -> None:
        """Write the parent's rows of the prefix (once), then write every row from now on."""
        if self.quiet:
            carry_rows(self.run_log, self.parent, self.counts)
            self.quiet = False


EpisodeLog = RunLog | PrefixLog
"""Where an episode logs: a :class:`RunLog`, or a :class:`PrefixLog` while a branch re-runs
its parent's prefix."""


class FrameLogger:
    """Measures and logs the scene; remembers the closest robot–hand distance seen."""

    def __init__(
        self, log: EpisodeLog, scene: Scene, body: ContainerBody,
        hands: list[HandBody | None], effort_model: EffortModel, true_mass_kg: float,
    ) -> None:  # fmt: skip
        self.log = log
        self.scene = scene
        self.body = body
        self.hands = hands
        self.effort_model = effort_model
        self.true_mass_kg = true_mass_kg
        self.min_hand_distance_m = math.inf
        self.hand_distance_now_m = math.inf
        self.hand_force_now_n = 0.0
        self.link_forces_now_n = np.zeros(2 * len(_BOXES))
        self.table_force_now_n = 0.0
        self.phase_step = 0
        self.commanded_width_m = rm.GRIPPER_STROKE_M
        self.effort = 0.0
        self._last_state_step = -1
        self._last_force_step = -1
        self._last_hands: list[FloatArray | None] = [None, None]
        self._last_region: FloatArray | None = None

    @property
    def quiet_prefix(self) -> PrefixLog | None:
        """The branch's :class:`PrefixLog` while it re-runs its prefix (measure only what the
        controller reads, count the rest), else None."""
        log = self.log
        return log if isinstance(log, PrefixLog) and log.quiet else None

    def phase(self, step: int, name: str) -> None:
        """Log a phase change (PHASE entity and a ``phase`` event)."""
        self.phase_step = step
        self.log.log(schema.PHASE, name, step=step)
        self.log.event("phase", step=step, phase=name)

    def log_hands(self, frame: int, hands_m: FloatArray) -> None:
        """Log the keypoints (2, 21, 3) the simulated hands are posed from and the person's
        body around them (on change)."""
        moved = False
        for side in range(2):
            last = self._last_hands[side]
            if last is not None and same_values(np.asarray(hands_m[side], np.float64), last):
                continue  # unchanged (held): the viewer keeps showing the latest row
            self._last_hands[side] = np.array(hands_m[side], dtype=np.float64)
            self.log.log(_HAND_KP[side], hands_m[side], frame=frame)
            moved = True
        if moved:
            prefix = self.quiet_prefix
            if prefix is not None:
                prefix.count(schema.SIM_PERSON, frame=frame)  # for the log alone
            else:
                self.log.log(schema.SIM_PERSON, body_boxes(hands_m), frame=frame)

    def region(self, frame: int, region: SafeRegion) -> None:
        """Log the safe region of a frame: interval and target every frame, the region's points
        when they change (the viewer keeps showing the latest)."""
        pts = region.points_m
        if self._last_region is None or not same_values(np.asarray(pts, np.float64),
                                                        self._last_region):
            self._last_region = np.array(pts, dtype=np.float64)
            self.log.log(schema.SAFE_REGION_POINTS, pts, frame=frame)
        self.log.log(
            schema.SAFE_REGION_INTERVAL, [region.z_min_m, region.z_max_m, float(region.n_parts)],
            frame=frame,
        )  # fmt: skip
        self.log.log(schema.GRASP_TARGET, region.target_m.reshape(1, 3), frame=frame)

    def _log_measured(self, entity: schema.Entity, measure: Callable[[], object],
                      step: int) -> None:  # fmt: skip
        """Log ``measure()`` at ``step``; while :attr:`quiet_prefix` only count the row (the
        measurement is for the log alone)."""
        prefix = self.quiet_prefix
        if prefix is not None:
            prefix.count(entity, step=step)
        else:
            self.log.log(entity, measure(), step=step)

    def _forces(self) -> list[float]:
        """CONTACT_FORCES row; also keeps the per-link table/hand forces of the same query."""
        sc = self.scene
        contacts = sc.robot_contacts()
        by_body: dict[int, float] = {}
        per_link = np.zeros((2, len(_BOXES)))  # tables, hands × links (base = row index 0)
        hand_bodies = {b for h in self.hands if h is not None for b in h.body_ids}
        tables = set(sc.tables)
        for link, other, force in contacts:
            by_body[other] = by_body.get(other, 0.0) + force
            if other in tables or other in hand_bodies:
                per_link[0 if other in tables else 1, min(link + 1, len(_BOXES) - 1)] += force
        self.link_forces_now_n = per_link.reshape(-1)
        hands = [
            sum(by_body.get(b, 0.0) for b in h.body_ids) if h is not None else 0.0
            for h in self.hands
        ]
        self.hand_force_now_n = hands[0] + hands[1]
        table = sum(by_body.get(t, 0.0) for t in sc.tables)
        self.table_force_now_n = table
        return [by_body.get(sc.container, 0.0), hands[0], hands[1], table]

    def _log_forces(self, step: int) -> None:
        prefix = self.quiet_prefix
        if prefix is not None:  # the parent measured the same
            row = np.asarray(prefix.parent_row(schema.CONTACT_FORCES), dtype=np.float64)
            self.hand_force_now_n = float(row[1]) + float(row[2])
            self.table_force_now_n = float(row[3])
            prefix.count(schema.CONTACT_FORCES, step=step)
            prefix.count(schema.ROBOT_LINK_CONTACT_FORCES, step=step)
            return
        self.log.log(schema.CONTACT_FORCES, self._forces(), step=step)
        self.log.log(schema.ROBOT_LINK_CONTACT_FORCES, self.link_forces_now_n, step=step)

    def step_forces(self, step: int, commanded_width_m: float, effort: float) -> None:
        """Per-step log of contact forces and the gripper (grasp and hold phases)."""
        self.commanded_width_m, self.effort = commanded_width_m, effort
        self._log_forces(step)
        self._log_measured(
            schema.GRIPPER, lambda: [self.scene.gripper_width(), commanded_width_m, effort], step
        )
        self._last_force_step = step

    def distances(self) -> list[float]:
        """Closest robot–hand distance per hand and their minimum, m (clamped)."""
        d = [
            self.scene.hand_distance(h) if h is not None else CLOSEST_QUERY_M for h in self.hands
        ]
        return [d[0], d[1], min(d)]

    def frame_state(self, step: int, force: bool = False) -> None:
        """Measure and log the per-frame state at physics step ``step``."""
        if step == self._last_state_step:
            return
        self._last_state_step = step
        sc = self.scene
        self._log_measured(schema.ROBOT_JOINTS, sc.joint_angles, step)
        self._log_measured(schema.ROBOT_LINKS, sc.link_poses, step)  # link frames
        if step != self._last_force_step:
            self._log_forces(step)  # measured even while quiet: the controller reads them
            self._log_measured(
                schema.GRIPPER, lambda: [sc.gripper_width(), self.commanded_width_m, self.effort],
                step,
            )  # fmt: skip
        prefix = self.quiet_prefix
        if prefix is not None:  # the parent measured the same
            dist = [float(v) for v in np.asarray(prefix.parent_row(schema.HAND_DISTANCE))]
        else:
            dist = self.distances()
        self.hand_distance_now_m = dist[2]
        self.min_hand_distance_m = min(self.min_hand_distance_m, dist[2])
        self.log.log(schema.HAND_DISTANCE, dist, step=step)
        self._log_measured(schema.SIM_CONTAINER_POSE,
                           lambda: np.concatenate(self.body.centroid_pose()), step)  # fmt: skip

    def tool_lowest_z(
        self, turn: FloatArray | None = None, about_m: FloatArray | None = None
    ) -> float:
        """Lowest world z of the links that move with the tool (the wrist's last two links,
        the gripper and its fingers; their boxes enclose the collision shapes), m — or, with
        ``turn`` (3×3, world) and ``about_m`` (the TCP), once the tool is turned by ``turn``
        about that point (the links taken as rigid with the tool)."""
        poses = self.link_box_poses()
        low = math.inf
        for i, box in enumerate(_BOXES):
            if box.name not in ("wrist_2", "wrist_3", "gripper", "finger_left", "finger_right"):
                continue
            x, y, z, w = poses[i, 3:]
            rot_row_z = np.array([2 * (x * z - y * w), 2 * (y * z + x * w),
                                  1 - 2 * (x * x + y * y)])  # z row of the rotation
            centre_z = float(poses[i, 2])
            if turn is not None and about_m is not None:
                rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                                rot_row_z])  # fmt: skip
                rot_row_z = matmul(turn, rot)[2]
                centre_z = float(about_m[2] + matmul(turn, poses[i, :3] - about_m)[2])
            reach = float(np.abs(rot_row_z) @ np.asarray(box.half_size_m, dtype=np.float64))
            low = min(low, centre_z - reach)
        return low

    def link_box_poses(self) -> FloatArray:
        """World poses (L, 7) of the box centres of the robot's links (link pose ∘ offset)."""
        poses = self.scene.link_poses()
        x, y, z, w = poses[:, 3], poses[:, 4], poses[:, 5], poses[:, 6]
        rot = np.stack(
            [
                np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
            ],
            axis=1,
        )
        out = poses.copy()
        out[:, :3] += np.einsum("lij,lj->li", rot, _OFFSETS)
        return out


def log_inputs(log: EpisodeLog, est: Estimates, config: dict[str, object],
               config_changes: tuple[tuple[int, dict[str, object]], ...] = ()) -> None:  # fmt: skip
    """Log everything the simulator reads from ``est`` and its ``config`` (the episode
    configuration as a JSON-ready dict; ``config_changes``: (video frame, the configuration
    from it on) where it changes) (schema.SIM_INPUTS), exactly, so the run can be
    simulated again from its log (``replay.sim_inputs.inputs_from_episode``). Into a
    :class:`PrefixLog` the per-frame inputs before its frame K are only counted (a branch's
    inputs before K are its parent's, carried over)."""
    log.log_static(schema.SIM_INPUT_CONFIG, config)
    log.log_static(schema.SIM_INPUT_SOURCE, {"source": est.source,
                                             "recording_id": est.recording_id,
                                             "filling_class": est.filling_class})
    log.log_static(schema.SIM_INPUT_PROPERTIES, [
        est.width_top_m, est.width_bottom_m, est.width_max_m, est.height_m, est.volume_ml,
        est.container_mass_kg, est.filling_mass_kg, est.mass_kg, est.frame_rate_hz,
        float(est.n_frames)])
    if len(est.shape_points_m):
        log.log_static(schema.SIM_INPUT_SHAPE, est.shape_points_m)
    profile = np.asarray(est.width_profile_m, dtype=np.float64).reshape(-1, 2)
    if len(profile) and np.isfinite(profile).all():
        log.log_static(schema.SIM_INPUT_PROFILE, np.stack(
            [profile[:, 1], np.zeros(len(profile)), profile[:, 0]], axis=1))
    poses = np.concatenate([est.centroid_m, est.orientation_xyzw], axis=1)
    hands = [schema.entity(schema.SIM_INPUT_HAND_KEYPOINTS, side=s) for s in schema.SIDES]
    prefix = log.frame if isinstance(log, PrefixLog) and log.quiet else 0
    live = log.run_log if isinstance(log, PrefixLog) else log

    def out(frame: int) -> EpisodeLog:  # rows before K are counted, the others written
        return log if frame < prefix else live

    for frame, changed in config_changes:
        out(frame).log(schema.SIM_INPUT_CONFIG_CHANGE, changed, frame=frame)
    for frame in range(est.n_frames):
        to = out(frame)
        to.log(schema.SIM_INPUT_CONTAINER_POSE, poses[frame], frame=frame)
        for side, entity in enumerate(hands):
            to.log(entity, est.hands_m[frame, side], frame=frame)
