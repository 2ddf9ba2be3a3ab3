"""The log contract: every entity path, its kind, shape, units and timeline.

Both sinks (Rerun ``.rrd`` and MCAP) and both readers are driven by this
module alone, so a path or unit is named exactly once. The MCAP topic of an
entity is ``"/" + path``.

Timelines
---------
``frame``
    Video frame index of the recording (30 Hz).
``sim_time``
    Duration since the start of the episode, in integer nanoseconds. Physics
    steps at 240 Hz; frame ``f`` starts at ``sim_time = f / 30 s`` so the two
    timelines are aligned: ``frame = floor(sim_ns * 30 / 1e9)``.

Every row carries both timelines: a frame entity gets ``sim_time`` of its
frame start, a physics entity gets the frame it falls into. MCAP
``log_time`` and ``publish_time`` are the ``sim_time`` nanoseconds.

Entity templates
----------------
Paths may contain ``{view}`` (``view1``/``view2``) and ``{side}``
(``left``/``right``) placeholders; :func:`entity` fills them in.

Examples
--------
>>> from replay import schema
>>> schema.entity(schema.HAND_KEYPOINTS_2D, view="view1", side="left").path
'world/cameras/view1/hands/left/keypoints'
>>> schema.ROBOT_JOINTS.fields[0]
'shoulder_pan_rad'
"""

from __future__ import annotations

import dataclasses
import enum
import string
from collections.abc import Iterator

SCHEMA_VERSION = "1.1"
"""Bumped when a path, kind or field changes; readers refuse other majors (1.1: the
BOXES3D kind, the tables, the person's body and the jug mesh)."""

FRAME_RATE_HZ = 30
PHYSICS_RATE_HZ = 240
STEPS_PER_FRAME = PHYSICS_RATE_HZ // FRAME_RATE_HZ
NS_PER_S = 1_000_000_000

VIEWS: tuple[str, ...] = ("view1", "view2")
SIDES: tuple[str, ...] = ("left", "right")


class Timeline(enum.Enum):
    """Which clock an entity is sampled on."""

    STATIC = "static"
    FRAME = "frame"
    SIM_TIME = "sim_time"


class Kind(enum.Enum):
    """What an entity holds; fixes its value type, Rerun archetype and MCAP schema.

    - VECTOR: float ``(len(fields),)`` → Rerun Scalars (named series); MCAP JSON.
    - POINTS3D: float ``(N, 3)`` m → Points3D; foxglove.PointCloud.
    - KEYPOINTS3D: float ``(21, 3)`` m, NaN = missing → Points3D + skeleton;
      foxglove.SceneUpdate.
    - POINTS2D: float ``(N, 3)`` x_px, y_px, confidence → Points2D;
      foxglove.ImageAnnotations.
    - BOX2D: float ``(4,)`` x0, y0, x1, y1 px → Boxes2D; foxglove.ImageAnnotations.
    - POLYGON2D: float ``(N, 2)`` px, a mask contour → LineStrips2D;
      foxglove.ImageAnnotations.
    - POSE: float ``(7,)`` x, y, z m + quaternion xyzw → Transform3D;
      foxglove.FrameTransform.
    - POSES: float ``(L, 7)``, one pose per link → Boxes3D (centres + rotations);
      foxglove.FrameTransforms.
    - BOXES3D: float ``(N, 10)``, one box per row: centre x, y, z m, half sizes x, y, z m,
      quaternion xyzw; a row of NaN is a box not shown → Boxes3D; foxglove.SceneUpdate
      (cubes).
    - MESH: :class:`Mesh` → Mesh3D; foxglove.SceneUpdate (triangles).
    - CALIBRATION: :class:`replay.calibration.CameraCalibration` (its ``k``,
      ``world_from_camera`` and size are logged) → Pinhole + Transform3D;
      foxglove.CameraCalibration + FrameTransform.
    - VIDEO: ``bytes``, one encoded access unit → VideoStream;
      foxglove.CompressedVideo.
    - IMAGE: ``bytes``, a JPEG or PNG file → EncodedImage; foxglove.CompressedImage.
    - TEXT: ``str`` → TextLog; foxglove.Log.
    - EVENT: :class:`Event` → TextLog; foxglove.Log.
    - RECORD: JSON-serialisable ``dict`` → TextDocument (JSON); MCAP JSON.
    """

    VECTOR = "vector"
    POINTS3D = "points3d"
    KEYPOINTS3D = "keypoints3d"
    POINTS2D = "points2d"
    BOX2D = "box2d"
    POLYGON2D = "polygon2d"
    POSE = "pose"
    POSES = "poses"
    BOXES3D = "boxes3d"
    MESH = "mesh"
    CALIBRATION = "calibration"
    VIDEO = "video"
    IMAGE = "image"
    TEXT = "text"
    EVENT = "event"
    RECORD = "record"


HEAVY_KINDS = frozenset({Kind.VIDEO, Kind.IMAGE})
"""Kinds a reader skips unless asked for them explicitly."""


@dataclasses.dataclass(frozen=True)
class Entity:
    """One logged entity (or a template with ``{view}``/``{side}`` placeholders).

    ``fields`` names the components of a VECTOR, each with its unit as a
    suffix (``_m``, ``_rad``, ``_n``, ``_kg``, ``_ml``, ``_s`` or ``_1`` for
    dimensionless). ``rows`` is the fixed first dimension of array kinds
    (``None`` = variable). ``allow_nan`` marks entities whose values may be
    missing (an undetected keypoint, no safe region).
    """

    path: str
    kind: Kind
    timeline: Timeline
    doc: str
    fields: tuple[str, ...] = ()
    rows: int | None = None
    allow_nan: bool = False
    unit: str = ""

    @property
    def topic(self) -> str:
        """MCAP topic: ``"/" + path``."""
        return "/" + self.path

    @property
    def is_template(self) -> bool:
        """True when the path still has ``{view}``/``{side}`` placeholders."""
        return "{" in self.path

    @property
    def placeholders(self) -> tuple[str, ...]:
        """Names of the placeholders in the path, in order."""
        return tuple(f for _, f, _, _ in string.Formatter().parse(self.path) if f)


def entity(template: Entity, **names: str) -> Entity:
    """Fill a template's ``{view}``/``{side}`` placeholders; validates the names."""
    for key, value in names.items():
        allowed = {"view": VIEWS, "side": SIDES}.get(key)
        if allowed is None or value not in allowed:
            raise ValueError(f"entity {template.path}: bad placeholder {key}={value!r}")
    missing = set(template.placeholders) - set(names)
    if missing:
        raise ValueError(f"entity {template.path}: missing placeholder(s) {sorted(missing)}")
    return dataclasses.replace(template, path=template.path.format(**names))


# --------------------------------------------------------------------------
# Hand layout (OpenPose hand, 21 keypoints) — used for skeletons in both sinks.
HAND_KEYPOINT_NAMES: tuple[str, ...] = (
    "wrist",
    "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_mcp", "index_pip", "index_dip", "index_tip",
    "middle_mcp", "middle_pip", "middle_dip", "middle_tip",
    "ring_mcp", "ring_pip", "ring_dip", "ring_tip",
    "little_mcp", "little_pip", "little_dip", "little_tip",
)  # fmt: skip
N_HAND_KEYPOINTS = len(HAND_KEYPOINT_NAMES)
HAND_SKELETON: tuple[tuple[int, int], ...] = tuple(
    edge
    for finger in range(5)
    for edge in (
        (0, 1 + 4 * finger),
        (1 + 4 * finger, 2 + 4 * finger),
        (2 + 4 * finger, 3 + 4 * finger),
        (3 + 4 * finger, 4 + 4 * finger),
    )
)
"""Bones as keypoint index pairs: wrist to each finger base, then along each finger."""

# Filling classes (DESIGN §4–5): order is the transition matrix's.
FILLING_CLASSES: tuple[str, ...] = (
    "empty", "pasta50", "pasta90", "rice50", "rice90", "water50", "water90", "unknown",
)  # fmt: skip

PHASES: tuple[str, ...] = ("approach", "grasp", "hold", "deliver", "release", "done")
OUTCOMES: tuple[str, ...] = (
    "delivered",  # grasped and released on the delivery table
    "not_executed",  # NE: no grasp executed (no safe region, never reached)
    "dropped",  # container fell after the person's constraint was released
    "tipped_over",  # delivered but tilted beyond phi
    "missed",  # released too far from the target
    "invalid_estimates",  # estimates unusable (NaN, empty shape, ...)
    "unreachable",  # target outside the arm's workspace
)
EVENT_NAMES: tuple[str, ...] = (
    "phase",
    "no_safe_region",
    "target_switch",
    "grasp",
    "release_constraint",
    "slip",
    "drop",
    "tip_over",
    "delivered",
    "hand_contact",
    "ik_residual",  # the arm cannot follow the commanded TCP path (IK residual above 1 cm)
    "hands_not_found",  # perception's hand detector found no hand in a view (or in 3D)
    "container_not_found",  # perception located the container in 3D in no frame
    "outcome",
    "finding",  # written by `handover diagnose`
    "error",
    "views_differ_in_length",  # input: the two views have different frame counts (warn)
    "annotation_missing",  # input: no annotation row, ground truth unknown (warn)
)

# --------------------------------------------------------------------------
S, F, T = Timeline.STATIC, Timeline.FRAME, Timeline.SIM_TIME

# Metadata and context.
META_RUN = Entity(
    "meta/run", Kind.RECORD, S,
    "Static run metadata: schema_version, run_id, recording_id, config, parameters, "
    "package_version, git_commit, seed, source (perception pipeline name).",
)  # fmt: skip
META_GROUND_TRUTH = Entity(
    "meta/ground_truth", Kind.RECORD, S,
    "Static ground truth of the recording when known: container id, dimensions (m), "
    "capacity_ml, container_mass_kg, filling type/level/density, filling_mass_kg, mass_kg.",
)  # fmt: skip

# Cameras (2D content lives under the camera entity so the viewer shows it on the image).
CAMERA = Entity("world/cameras/{view}", Kind.CALIBRATION, S, "Intrinsics and world_from_camera.")
CAMERA_VIDEO = Entity(
    "world/cameras/{view}/video", Kind.VIDEO, F, "Encoded video access units (AV1 or H.264)."
)
CAMERA_IMAGE = Entity("world/cameras/{view}/image", Kind.IMAGE, F, "JPEG frames.")
CONTAINER_MASK = Entity(
    "world/cameras/{view}/container/mask", Kind.POLYGON2D, F,
    "Outer contour of the tracked container mask, px.", allow_nan=True,
)  # fmt: skip
CONTAINER_BOX = Entity(
    "world/cameras/{view}/container/box", Kind.BOX2D, F,
    "Tracked container box x0, y0, x1, y1 px.", allow_nan=True, rows=4,
)  # fmt: skip
HAND_KEYPOINTS_2D = Entity(
    "world/cameras/{view}/hands/{side}/keypoints", Kind.POINTS2D, F,
    "2D hand keypoints x_px, y_px, confidence.", rows=N_HAND_KEYPOINTS, allow_nan=True,
)  # fmt: skip
GT_CONTAINER_MASK = Entity(
    "world/cameras/{view}/gt/container/mask", Kind.POLYGON2D, F,
    "Ground-truth container mask contour, px.", allow_nan=True,
)  # fmt: skip
GT_JUG_MASK = Entity(
    "world/cameras/{view}/gt/jug/mask", Kind.POLYGON2D, F,
    "Ground-truth jug mask contour, px.", allow_nan=True,
)  # fmt: skip

# Perception in 3D (world frame = calibration board, z up, metres).
HAND_KEYPOINTS_RAW = Entity(
    "world/perception/hands/{side}/keypoints_raw", Kind.KEYPOINTS3D, F,
    "Triangulated hand keypoints before filtering, m.", rows=N_HAND_KEYPOINTS, allow_nan=True,
)  # fmt: skip
HAND_KEYPOINTS = Entity(
    "world/perception/hands/{side}/keypoints", Kind.KEYPOINTS3D, F,
    "Kalman-filtered hand keypoints, m.", rows=N_HAND_KEYPOINTS, allow_nan=True,
)  # fmt: skip
HAND_POSE = Entity(
    "world/perception/hands/{side}/pose", Kind.POSE, F,
    "Hand rigid frame (x = right, y = up, z = direction), m + quaternion.", allow_nan=True,
)  # fmt: skip
CONTAINER_CENTROID_RAW = Entity(
    "world/perception/container/centroid_raw", Kind.POINTS3D, F,
    "Triangulated container centroid before filtering, m.", rows=1, allow_nan=True,
)  # fmt: skip
CONTAINER_CENTROID = Entity(
    "world/perception/container/centroid", Kind.POINTS3D, F,
    "Kalman-filtered container centroid, m.", rows=1, allow_nan=True,
)  # fmt: skip
CONTAINER_POSE = Entity(
    "world/perception/container/pose", Kind.POSE, F,
    "Estimated container pose (centroid + hand orientation).", allow_nan=True,
)  # fmt: skip
CONTAINER_SHAPE = Entity(
    "world/perception/container/pose/shape", Kind.POINTS3D, F,
    "LoDE sparse point cloud in the container frame (centroid-relative, z up), m.",
)  # fmt: skip
CONTAINER_MESH = Entity(
    "world/perception/container/pose/mesh", Kind.MESH, S,
    "Watertight mesh built from the LoDE cloud, container frame, m.",
)  # fmt: skip
CONTAINER_DIMENSIONS = Entity(
    "perception/container/dimensions", Kind.VECTOR, F, "LoDE dimensions.",
    fields=("width_top_m", "width_bottom_m", "width_max_m", "height_m", "volume_ml"),
    allow_nan=True,
)  # fmt: skip
FILLING_PROBS_VIEW = Entity(
    "perception/filling/{view}/probabilities", Kind.VECTOR, F,
    "Per-view filling classifier probabilities.", fields=tuple(f"{c}_1" for c in FILLING_CLASSES),
    allow_nan=True,
)  # fmt: skip
FILLING_PROBS = Entity(
    "perception/filling/probabilities", Kind.VECTOR, F,
    "Filling probabilities fused over views and time.",
    fields=tuple(f"{c}_1" for c in FILLING_CLASSES),
)  # fmt: skip
FILLING_DECISION = Entity(
    "perception/filling/decision", Kind.TEXT, F, "Fused filling class (one of FILLING_CLASSES)."
)
MASS_ESTIMATE = Entity(
    "perception/mass", Kind.VECTOR, F, "Estimated masses.",
    fields=("container_kg", "filling_kg", "total_kg"), allow_nan=True,
)  # fmt: skip

# Ground truth in 3D.
GT_CONTAINER_POSE = Entity(
    "world/gt/container/pose", Kind.POSE, F, "True container pose (centroid).", allow_nan=True
)
GT_JUG_POSE = Entity("world/gt/jug/pose", Kind.POSE, F, "True jug pose.", allow_nan=True)
GT_JUG_MESH = Entity(
    "world/gt/jug/pose/mesh", Kind.MESH, S,
    "The jug's surface (replay.jug.jug_mesh) in the jug frame (origin at the centroid, z up, "
    "spout at +x), m; drawn at GT_JUG_POSE.",
)  # fmt: skip
GT_HAND_KEYPOINTS = Entity(
    "world/gt/hands/{side}/keypoints", Kind.KEYPOINTS3D, F,
    "True hand keypoints, m.", rows=N_HAND_KEYPOINTS, allow_nan=True,
)  # fmt: skip
GT_CONTAINER_SHAPE = Entity(
    "world/gt/container/pose/shape", Kind.POINTS3D, S, "True container surface points, m."
)

# Simulation (sim_time unless stated).
ROBOT_JOINTS = Entity(
    "robot/joints", Kind.VECTOR, T, "UR5 joint angles.",
    fields=(
        "shoulder_pan_rad", "shoulder_lift_rad", "elbow_rad",
        "wrist_1_rad", "wrist_2_rad", "wrist_3_rad",
    ),
)  # fmt: skip
ROBOT_LINKS = Entity(
    "world/sim/robot/links", Kind.POSES, T, "World poses of the arm and gripper links."
)
ROBOT_LINK_GEOMETRY = Entity(
    "world/sim/robot/geometry", Kind.RECORD, S,
    "Per link: name and box half-sizes (m) drawn at each pose of ROBOT_LINKS.",
)  # fmt: skip
GRIPPER = Entity(
    "robot/gripper", Kind.VECTOR, T, "Gripper state.",
    fields=("width_m", "commanded_width_m", "effort_n"),
)  # fmt: skip
CONTACT_FORCES = Entity(
    "sim/contact_forces", Kind.VECTOR, T, "Sum of contact normal forces on the robot.",
    fields=("container_n", "left_hand_n", "right_hand_n", "table_n"),
)  # fmt: skip
ROBOT_LINK_NAMES: tuple[str, ...] = (
    "base", "shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3",
    "gripper", "finger_left", "finger_right",
)  # fmt: skip
"""The simulated robot's links, in the order of ROBOT_LINKS rows and ROBOT_LINK_GEOMETRY."""
ROBOT_LINK_CONTACT_FORCES = Entity(
    "sim/robot_contact_forces", Kind.VECTOR, T,
    "Per robot link: Σ contact normal force against the tables (<link>_table_n), then against "
    "the person's hands (<link>_hands_n), N.",
    fields=tuple(f"{link}_table_n" for link in ROBOT_LINK_NAMES)
    + tuple(f"{link}_hands_n" for link in ROBOT_LINK_NAMES),
)  # fmt: skip
HAND_DISTANCE = Entity(
    "sim/robot_hand_distance", Kind.VECTOR, T,
    "Closest robot-hand distance, clamped at 0.", fields=("left_m", "right_m", "min_m"),
)  # fmt: skip
SIM_CONTAINER_POSE = Entity(
    "world/sim/container/pose", Kind.POSE, T, "Simulated container body pose (centroid)."
)
SIM_CONTAINER_MESH = Entity(
    "world/sim/container/pose/mesh", Kind.MESH, S, "Collision mesh of the simulated container."
)
SIM_TABLES = Entity(
    "world/sim/tables", Kind.BOXES3D, S,
    "The simulated tables as boxes: the handover table (the person's), then the delivery "
    "table the robot puts the container on.", rows=2,
)  # fmt: skip
SIM_PERSON = Entity(
    "world/sim/person/body", Kind.BOXES3D, F,
    "The person's body as boxes (sim.person_body): torso, head, then left upper arm, left "
    "forearm, right upper arm, right forearm, the arms ending at the wrists the simulated "
    "hands are posed from (NaN rows: a hand never seen); logged when the hands move.",
    rows=6, allow_nan=True,
)  # fmt: skip
SIM_HAND_KEYPOINTS = Entity(
    "world/sim/hands/{side}/keypoints", Kind.KEYPOINTS3D, F,
    "Keypoints the simulated hand is posed from (estimates, held after the recording ends).",
    rows=N_HAND_KEYPOINTS, allow_nan=True,
)  # fmt: skip
SAFE_REGION_POINTS = Entity(
    "world/sim/safe_region/points", Kind.POINTS3D, F,
    "Shape points inside the chosen safe grasp region, world m.",
)  # fmt: skip
SAFE_REGION_INTERVAL = Entity(
    "sim/safe_region/interval", Kind.VECTOR, F,
    "Chosen region in the container frame (NaN = no region) and count of disjoint parts.",
    fields=("z_min_m", "z_max_m", "n_parts_1"), allow_nan=True,
)  # fmt: skip
GRASP_TARGET = Entity(
    "world/sim/grasp_target", Kind.POINTS3D, F, "Grasp target g, world m (NaN = none).",
    rows=1, allow_nan=True,
)  # fmt: skip
PHASE = Entity("sim/phase", Kind.TEXT, T, "Controller phase (one of PHASES), logged on change.")
GRASP_FORCES = Entity(
    "sim/grasp/forces", Kind.VECTOR, T,
    "At grasp: predicted F~ from the estimated mass, required F^ at the true mass, normal "
    "force measured after releasing the person's constraint, and the issued effort.",
    fields=("predicted_n", "required_n", "measured_n", "effort_n"), allow_nan=True,
)  # fmt: skip
MASSES = Entity(
    "sim/masses", Kind.VECTOR, S, "Estimated and true container+filling mass.",
    fields=("estimated_kg", "true_kg"), allow_nan=True,
)  # fmt: skip
DELIVERY = Entity(
    "sim/delivery", Kind.VECTOR, T,
    "At release: distance from the container base centre to the target, and tilt.",
    fields=("distance_m", "tilt_rad"), allow_nan=True,
)  # fmt: skip
SCORES = Entity(
    "scores", Kind.VECTOR, T,
    "psi_h, psi_f, psi_f measured, delivery (NaN where not executed), mass bias.",
    fields=("human_safety_1", "object_safety_1", "object_safety_measured_1", "delivery_1",
            "mass_bias_1"),
    allow_nan=True,
)  # fmt: skip
# What the simulator reads (its inputs), logged by the simulator itself so a run can be
# re-simulated or branched from its log alone (``handover resimulate`` / ``branch``).
SIM_INPUT_CONTAINER_POSE = Entity(
    "world/sim/inputs/container/pose", Kind.POSE, F,
    "Estimated container pose the simulator replays (centroid + orientation), every frame "
    "of the recording, NaN where lost.", allow_nan=True,
)  # fmt: skip
SIM_INPUT_HAND_KEYPOINTS = Entity(
    "world/sim/inputs/hands/{side}/keypoints", Kind.KEYPOINTS3D, F,
    "Estimated hand keypoints the simulator replays, every frame of the recording, m.",
    rows=N_HAND_KEYPOINTS, allow_nan=True,
)  # fmt: skip
SIM_INPUT_SHAPE = Entity(
    "world/sim/inputs/container/shape", Kind.POINTS3D, S,
    "Estimated shape points (container frame, centroid-relative, z up), m.",
)  # fmt: skip
SIM_INPUT_PROFILE = Entity(
    "world/sim/inputs/container/profile", Kind.POINTS3D, S,
    "Estimated width profile as points (radius_m, 0, z_m) in the container frame.",
)  # fmt: skip
SIM_INPUT_PROPERTIES = Entity(
    "sim/inputs/properties", Kind.VECTOR, S, "Estimated properties the simulator reads.",
    fields=("width_top_m", "width_bottom_m", "width_max_m", "height_m", "volume_ml",
            "container_mass_kg", "filling_mass_kg", "mass_kg", "frame_rate_hz", "n_frames_1"),
    allow_nan=True,
)  # fmt: skip
SIM_INPUT_CONFIG = Entity(
    "sim/inputs/config", Kind.RECORD, S,
    "The episode configuration the simulator ran with (sim.episode_state.EpisodeConfig; "
    "paths as text, score parameters as a dict).",
)  # fmt: skip
SIM_INPUT_CONFIG_CHANGE = Entity(
    "sim/inputs/config_change", Kind.RECORD, F,
    "The configuration in effect from this video frame on, where the run changed it (a "
    "what-if branch and its ancestors), as SIM_INPUT_CONFIG records it. No rows when the "
    "run kept one configuration.",
)  # fmt: skip
SIM_INPUT_SOURCE = Entity(
    "sim/inputs/source", Kind.RECORD, S,
    "Where the estimates came from: source, recording_id, filling_class.",
)  # fmt: skip
OUTCOME = Entity("sim/outcome", Kind.TEXT, T, "Final outcome (one of OUTCOMES).")
EVENTS = Entity("events", Kind.EVENT, T, "Named events: see EVENT_NAMES.")

del S, F, T

SIM_INPUTS: tuple[Entity, ...] = (
    SIM_INPUT_CONTAINER_POSE, SIM_INPUT_HAND_KEYPOINTS, SIM_INPUT_SHAPE, SIM_INPUT_PROFILE,
    SIM_INPUT_PROPERTIES, SIM_INPUT_SOURCE, SIM_INPUT_CONFIG, SIM_INPUT_CONFIG_CHANGE, MASSES,
    META_RUN,
)  # fmt: skip
"""Entities a simulator run reads from (with ``meta/run``'s seed): enough to run it
again. Every other ``sim/``, ``robot/``, ``world/sim/`` entity, ``scores`` and ``events``
are its outputs (:data:`SIM_OUTPUT_PREFIXES`)."""
SIM_OUTPUT_PREFIXES: tuple[str, ...] = ("sim/", "robot/", "world/sim/", "scores", "events")
SIM_EVENT_NAMES: frozenset[str] = frozenset({
    "phase", "no_safe_region", "target_switch", "grasp", "release_constraint", "slip", "drop",
    "tip_over", "delivered", "hand_contact", "ik_residual", "outcome", "error"})  # fmt: skip
"""Names of the :data:`EVENTS` the simulator logs (perception's events of the same name,
``phase``, carry a ``stage``; ``replay.carry.is_sim_event``)."""


@dataclasses.dataclass(frozen=True)
class Mesh:
    """A triangle mesh: ``vertices_m`` (V, 3) float, ``triangles`` (F, 3) int."""

    vertices_m: object  # np.ndarray
    triangles: object  # np.ndarray


@dataclasses.dataclass(frozen=True)
class Event:
    """A named event. ``detail`` must be JSON-serialisable."""

    name: str
    level: str = "info"  # "debug" | "info" | "warn" | "error"
    detail: dict[str, object] = dataclasses.field(default_factory=dict)


def all_entities() -> Iterator[Entity]:
    """Every entity and template declared in this module, in declaration order."""
    for value in globals().values():
        if isinstance(value, Entity):
            yield value


def expand(template: Entity) -> list[Entity]:
    """All concrete entities of a template (every view and side it names)."""
    combos: list[dict[str, str]] = [{}]
    for name in template.placeholders:
        choices = VIEWS if name == "view" else SIDES
        combos = [dict(c, **{name: v}) for c in combos for v in choices]
    return [entity(template, **c) for c in combos]


def concrete_entities() -> list[Entity]:
    """Every concrete entity path of the schema (templates expanded)."""
    return [e for t in all_entities() for e in expand(t)]


def by_path(path: str) -> Entity:
    """Look up a concrete entity by its path (or MCAP topic); KeyError when unknown."""
    path = path.lstrip("/")
    for e in concrete_entities():
        if e.path == path:
            return e
    raise KeyError(path)


def frame_to_ns(frame: int) -> int:
    """Start of video frame ``frame`` on the sim_time timeline, ns (rounded up, exact)."""
    return -((-frame * NS_PER_S) // FRAME_RATE_HZ)


def step_to_ns(step: int) -> int:
    """Physics step ``step`` on the sim_time timeline, ns (rounded up, exact).

    ``step_to_ns(f * STEPS_PER_FRAME) == frame_to_ns(f)`` for every frame ``f``.
    """
    return -((-step * NS_PER_S) // PHYSICS_RATE_HZ)


def ns_to_frame(t_ns: int) -> int:
    """The video frame a sim_time instant falls into."""
    return (t_ns * FRAME_RATE_HZ) // NS_PER_S
