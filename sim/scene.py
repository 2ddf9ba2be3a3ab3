"""The handover world in PyBullet (DIRECT): tables, the UR5 + gripper, the person's hands
and the container, with collision groups and the measurement queries.

World = the calibration-board frame, z up, metres, exactly the frame of the
estimates and of every other log entity: the board lies on the handover table,
so the table top is z = 0 (``TABLE_TOP_Z_M``) and the tables (``TABLE_HEIGHT_M``
= 0.625 m tall, DESIGN §5) stand below it — the reference code's "table top
height added to vision z" expressed the other way round, so nothing is
shifted between perception, simulation and the logs. The robot stands at +y
(on the table top) facing the person
(at −y); the delivery table is to the robot's right (+x) with the target on
its top. Collision groups: the hands touch only the robot; the container
touches the robot, and the tables only once grasped (:meth:`Scene.enable_container_table`).
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from replay.schema import PHYSICS_RATE_HZ
from sim import kinematics as kin
from sim import robot_model as rm
from sim.hand_body import HandBody

FloatArray = NDArray[np.float64]

DT_S = 1.0 / PHYSICS_RATE_HZ
TABLE_TOP_Z_M = 0.0
TABLE_HEIGHT_M = 0.625
ROBOT_BASE_M = (0.0, 0.75, TABLE_TOP_Z_M)
HANDOVER_TABLE = ((0.0, -0.20), (0.60, 0.40))  # centre xy, half sizes xy
DELIVERY_TABLE = ((0.55, 0.40), (0.20, 0.20))
DELIVERY_TARGET_M = (0.50, 0.40, TABLE_TOP_Z_M)
HOME_JOINTS_RAD = (-0.5389, -2.055, 2.3014, -0.2463, -5.2513, 1.5708)  # TCP 0.4 m out, 0.9 m up
G_ROBOT, G_CONTAINER, G_HAND, G_TABLE = 1, 2, 4, 8
CLOSEST_QUERY_M = 1.0
"""Closest-point queries look this far; farther counts as this distance."""
# Tool orientation: approach (tool z) towards the person (−y), fingers close along world x,
# pad height (tool x) vertical (up).
TOOL_QUAT_XYZW = (0.5, -0.5, 0.5, 0.5)
TOOL_ROTATION = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
_ARM_FORCES_N = [t * 4 for t in rm.UR5_MAX_TORQUES_NM]  # the arm's motors: torque limits
_ARM_POSITION_GAINS = [0.3] * 6
_ARM_VELOCITY_GAINS = [1.0] * 6


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """Physics parameters of the world."""

    solver_iterations: int = 150
    gravity_m_s2: float = 9.81
    robot_base_m: tuple[float, float, float] = ROBOT_BASE_M
    delivery_target_m: tuple[float, float, float] = DELIVERY_TARGET_M
    pad_friction: float = 1.0


@dataclasses.dataclass
class Scene:
    """Handles of one world. Build with :func:`build_scene`; ``close()`` when done."""

    client: int
    config: SceneConfig
    robot: int
    arm_joints: list[int]
    finger_joints: list[int]
    tcp_link: int
    tables: list[int]
    hands: list[HandBody] = dataclasses.field(default_factory=list)
    container: int = -1

    # -- robot ---------------------------------------------------------------------
    def joint_angles(self) -> FloatArray:
        """Arm joint angles (6,), rad."""
        states = p.getJointStates(self.robot, self.arm_joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def gripper_width(self) -> float:
        """Measured opening between the pads, m (sum of both finger joints)."""
        states = p.getJointStates(self.robot, self.finger_joints, physicsClientId=self.client)
        return float(states[0][0] + states[1][0])

    def tcp_pose(self) -> tuple[FloatArray, FloatArray]:
        """World position (3,) and quaternion xyzw (4,) of the tool centre point."""
        st = p.getLinkState(
            self.robot, self.tcp_link, computeForwardKinematics=True, physicsClientId=self.client
        )
        return np.asarray(st[4]), np.asarray(st[5])

    def link_poses(self) -> FloatArray:
        """World poses (L, 7) of the links of ``robot_model.LINK_NAMES`` (link frames)."""
        pos, q = p.getBasePositionAndOrientation(self.robot, physicsClientId=self.client)
        rows = [np.concatenate([pos, q])]
        states = p.getLinkStates(
            self.robot, list(range(9)), computeForwardKinematics=True, physicsClientId=self.client
        )
        # link indices 0..5 arm, 6 gripper, 7/8 fingers (9 = tcp, not drawn)
        for st in states:
            rows.append(np.concatenate([st[4], st[5]]))
        return np.asarray(rows)

    def ik(self, position_m: FloatArray, q0: FloatArray) -> FloatArray:
        """Arm joint angles (6,) rad putting the TCP at ``position_m`` with the tool orientation
        (damped least squares from ``q0``, within the ±2π joint limits)."""
        return self.ik_with_residual(position_m, q0)[0]

    def ik_with_residual(
        self, position_m: FloatArray, q0: FloatArray, rotation: FloatArray | None = None
    ) -> tuple[FloatArray, float]:
        """:meth:`ik` and the TCP position error (m) its solution leaves; ``rotation`` (3×3,
        world) instead of the tool orientation when given (a turned tool at the delivery)."""
        rot = TOOL_ROTATION if rotation is None else np.asarray(rotation, np.float64)
        return kin.ik(np.asarray(position_m, np.float64), rot, q0, self.base_transform,
                      rest=np.asarray(HOME_JOINTS_RAD))  # fmt: skip

    @property
    def base_transform(self) -> FloatArray:
        """World-from-robot-base 4×4 transform."""
        return kin.base_transform(self.config.robot_base_m)

    def command_arm(self, q: FloatArray | list[float],
                    qdot: FloatArray | list[float] | None = None) -> None:  # fmt: skip
        """Position-control the arm joints towards ``q`` (rad) with velocity feed-forward
        ``qdot`` (rad/s), torque-limited (lists of floats are taken as they are: the
        episode's per-step call)."""
        target = q if isinstance(q, list) else np.asarray(q, np.float64).tolist()
        vel = [0.0] * 6 if qdot is None else (
            qdot if isinstance(qdot, list) else np.asarray(qdot, np.float64).tolist())
        p.setJointMotorControlArray(
            self.robot, self.arm_joints, p.POSITION_CONTROL,
            targetPositions=target, targetVelocities=vel,
            forces=_ARM_FORCES_N, positionGains=_ARM_POSITION_GAINS,
            velocityGains=_ARM_VELOCITY_GAINS, physicsClientId=self.client,
        )  # fmt: skip

    def command_gripper(self, width_m: float, force_n: float) -> None:
        """Drive both fingers towards a pad-to-pad opening ``width_m`` with at most ``force_n``
        per finger (the effort-limited motor).

        Closing is velocity-controlled under the force limit, each finger until it meets
        something or reaches ``width_m / 2``, so both pads push with the full force on an
        object that is not centred between them (a real parallel gripper self-centres);
        opening and holding at the limit are position-controlled.
        """
        half = float(np.clip(width_m / 2, 0.0, rm.FINGER_TRAVEL_M))
        states = p.getJointStates(self.robot, self.finger_joints, physicsClientId=self.client)
        for j, st in zip(self.finger_joints, states, strict=True):
            if st[0] > half + 1e-4:
                p.setJointMotorControl2(
                    self.robot, j, p.VELOCITY_CONTROL, targetVelocity=-0.15,
                    force=float(force_n), physicsClientId=self.client,
                )  # fmt: skip
            else:
                p.setJointMotorControl2(
                    self.robot, j, p.POSITION_CONTROL, targetPosition=half, force=float(force_n),
                    maxVelocity=0.15, positionGain=0.5, physicsClientId=self.client,
                )  # fmt: skip

    def reset_arm(self, q: FloatArray) -> None:
        """Teleport the arm to ``q`` (rad) and hold it there."""
        for j, v in zip(self.arm_joints, q, strict=True):
            p.resetJointState(self.robot, j, float(v), physicsClientId=self.client)
        self.command_arm(np.asarray(q))

    # -- measurements ------------------------------------------------------------------
    def normal_force(self, other: int, link: int | None = None) -> float:
        """Σ |normal force| over the robot's contact points with body ``other``, N."""
        kw = {} if link is None else {"linkIndexA": link}
        pts = p.getContactPoints(self.robot, other, physicsClientId=self.client, **kw)
        return float(sum(abs(c[9]) for c in pts))

    def hand_force(self, hand: HandBody) -> float:
        """Σ |normal force| between the robot and every part of ``hand``, N."""
        return float(sum(self.normal_force(b) for b in hand.body_ids))

    def table_force(self) -> float:
        """Σ |normal force| between the robot and the tables, N."""
        return float(sum(self.normal_force(t) for t in self.tables))

    def hand_distance(self, hand: HandBody) -> float:
        """Closest robot–hand distance, clamped at 0 and at ``CLOSEST_QUERY_M``, m.

        Exact: the palm is queried first, then the bones from the one reaching farthest from
        the palm; once the triangle inequality (palm distance − a bone's reach from the
        palm) says no bone left can be closer than the best so far, the search stops, and
        each bone is searched only within that best distance.
        """
        best = CLOSEST_QUERY_M
        for c in p.getClosestPoints(self.robot, hand.palm_id, best, physicsClientId=self.client):
            best = min(best, c[8])
        d_palm = best
        reach = hand.bone_reach_m
        if reach is None:
            order: list[int] = list(range(len(hand.bone_ids)))
        else:
            order = np.argsort(-reach, kind="stable").tolist()
        for i in order:
            if reach is not None and d_palm - reach[i] >= best:
                break  # the bones after it reach less far: none can be closer
            for c in p.getClosestPoints(self.robot, hand.bone_ids[i], best,
                                        physicsClientId=self.client):  # fmt: skip
                best = min(best, c[8])
        return max(best, 0.0)

    def contact_forces_by_body(self) -> dict[int, float]:
        """Σ |normal force| of the robot's contacts, per other body id, N (one query)."""
        out: dict[int, float] = {}
        for _, other, force in self.robot_contacts():
            out[other] = out.get(other, 0.0) + force
        return out

    def robot_contacts(self) -> list[tuple[int, int, float]]:
        """``(robot link index (-1 base), other body id, |normal force| N)`` per contact point."""
        out = []
        for c in p.getContactPoints(self.robot, physicsClientId=self.client):
            mine = c[1] == self.robot
            out.append((c[3] if mine else c[4], c[2] if mine else c[1], abs(c[9])))
        return out

    def container_table_force(self) -> float:
        """Σ |normal force| between the container and the tables, N (what the table carries)."""
        return float(sum(
            abs(c[9]) for t in self.tables
            for c in p.getContactPoints(self.container, t, physicsClientId=self.client)
        ))  # fmt: skip

    def finger_contacts(self) -> int:
        """Number of contact points between the pads and the container."""
        return sum(
            len(p.getContactPoints(self.robot, self.container, linkIndexA=j,
                                   physicsClientId=self.client))
            for j in self.finger_joints
        )  # fmt: skip

    def enable_container_table(self) -> None:
        """Let the container collide with the tables (from the grasp on)."""
        p.setCollisionFilterGroupMask(
            self.container, -1, G_CONTAINER, G_ROBOT | G_TABLE, physicsClientId=self.client
        )

    def step(self) -> None:
        """One physics step (1/240 s)."""
        p.stepSimulation(physicsClientId=self.client)

    def close(self) -> None:
        """Disconnect the physics server."""
        p.disconnect(physicsClientId=self.client)


def table_boxes() -> FloatArray:
    """The handover table and the delivery table as box rows (2, 10): centre x, y, z m, half
    sizes x, y, z m, quaternion xyzw (the bodies :func:`build_scene` makes)."""
    return np.array([[cx, cy, TABLE_TOP_Z_M - TABLE_HEIGHT_M / 2, hx, hy, TABLE_HEIGHT_M / 2,
                      0.0, 0.0, 0.0, 1.0]
                     for (cx, cy), (hx, hy) in (HANDOVER_TABLE, DELIVERY_TABLE)])  # fmt: skip


def _table(client: int, centre_xy: tuple[float, float], half_xy: tuple[float, float]) -> int:
    half = [half_xy[0], half_xy[1], TABLE_HEIGHT_M / 2]
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=half, rgbaColor=[0.6, 0.5, 0.4, 1], physicsClientId=client
    )
    body = p.createMultiBody(
        0.0, col, vis, [centre_xy[0], centre_xy[1], TABLE_TOP_Z_M - TABLE_HEIGHT_M / 2],
        physicsClientId=client,
    )
    p.setCollisionFilterGroupMask(body, -1, G_TABLE, G_ROBOT | G_CONTAINER, physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=0.8, physicsClientId=client)
    return int(body)  # pybullet is untyped: its body ids are ints


def build_scene(config: SceneConfig, urdf_dir: Path | None = None) -> Scene:
    """Connect a DIRECT server and build the tables and the robot (at its home pose)."""
    client = p.connect(p.DIRECT)
    p.setPhysicsEngineParameter(
        fixedTimeStep=DT_S, numSolverIterations=int(config.solver_iterations),
        deterministicOverlappingPairs=1, physicsClientId=client,
    )  # fmt: skip
    p.setGravity(0, 0, -config.gravity_m_s2, physicsClientId=client)
    folder = urdf_dir if urdf_dir is not None else Path(tempfile.gettempdir()) / "handover_urdf"
    urdf = rm.write_urdf(folder)
    base_q = p.getQuaternionFromEuler([0.0, 0.0, math.pi / 2])
    robot = p.loadURDF(
        str(urdf), list(config.robot_base_m), base_q, useFixedBase=True,
        flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client,
    )  # fmt: skip
    names = {p.getJointInfo(robot, j, physicsClientId=client)[1].decode(): j
             for j in range(p.getNumJoints(robot, physicsClientId=client))}  # fmt: skip
    arm = [names[n] for n in rm.ARM_JOINTS]
    fingers = [names[n] for n in rm.FINGER_JOINTS]
    tcp = names["tcp_joint"]
    for link in range(-1, p.getNumJoints(robot, physicsClientId=client)):
        p.setCollisionFilterGroupMask(
            robot, link, G_ROBOT, G_CONTAINER | G_HAND | G_TABLE, physicsClientId=client
        )
    for j in fingers:
        p.changeDynamics(
            robot, j, lateralFriction=config.pad_friction, spinningFriction=0.02,
            physicsClientId=client,
        )  # fmt: skip
    tables = [_table(client, *HANDOVER_TABLE), _table(client, *DELIVERY_TABLE)]
    for table in tables:  # the base and shoulder stand on the table top: not a contact
        for link in (-1, 0):
            p.setCollisionFilterPair(robot, table, link, -1, 0, physicsClientId=client)
    scene = Scene(client, config, robot, arm, fingers, tcp, tables)
    scene.reset_arm(np.asarray(HOME_JOINTS_RAD))
    for j in fingers:
        p.resetJointState(robot, j, rm.FINGER_TRAVEL_M, physicsClientId=client)
    scene.command_gripper(rm.GRIPPER_STROKE_M, 20.0)
    return scene
