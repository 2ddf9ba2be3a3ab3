"""Configuration, result and mutable state of one episode (plain dataclasses)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from replay.episode_scores import Measurements
from replay.scoring import ScoreParameters
from sim import robot_model as rm

FloatArray = NDArray[np.float64]
MAX_REACH_M = 0.95  # shoulder to TCP


@dataclasses.dataclass(frozen=True)
class EpisodeConfig:
    """Parameters of one episode (lengths m, times s, forces N)."""

    safe_grasp: bool = True
    solver_iterations: int = 150
    seed: int = 0
    start_frame: int = 0
    hold_after_end_s: float = 2.0
    standoff_m: float = 0.15
    hold_standoff_m: float = 0.25
    max_person_speed_m_s: float = 0.08
    trigger_m: float = 0.01
    max_speed_m_s: float = 0.5
    max_accel_m_s2: float = 2.0
    gain: float = 0.5
    close_steps: int = 100
    hold_steps: int = 100
    tighter_m: float = 0.01
    deliver_timeout_s: float = 6.0
    settle_s: float = 1.0
    open_s: float = 0.3
    effort_override: float | None = None
    effort_model_path: Path | None = None
    cache_dir: Path | None = None
    container_constraint_n: float = 100.0
    score_params: ScoreParameters = dataclasses.field(default_factory=ScoreParameters)


def config_record(cfg: EpisodeConfig) -> dict[str, object]:
    """``cfg`` as a JSON-ready dict (paths as text, score parameters as a dict): what the
    logs record and ``sim.whatif.config_from_logged`` reads back."""
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(cfg).items()}


@dataclasses.dataclass(frozen=True)
class EpisodeResult:
    """What an episode ended with: outcome, raw measurements, scores and its length;
    ``reason`` says why when the outcome needs it (the estimates' problem for
    ``invalid_estimates``, the blocked arm for ``not_executed``), else empty."""

    outcome: str
    measurements: Measurements
    scores: dict[str, float]
    n_steps: int
    events: tuple[str, ...]
    reason: str = ""


@dataclasses.dataclass
class State:
    """Mutable per-episode controller state (phase, targets, measurements so far)."""

    phase: str = "approach"
    stage: str = "pre"
    step: int = 0
    events: list[str] = dataclasses.field(default_factory=list)
    goal_m: FloatArray | None = None
    prev_part: tuple[int, float] | None = None  # (part index, its target z in m)
    had_region: bool | None = None
    out_of_reach_frames: int = 0
    ik_bad_frames: int = 0  # consecutive frames whose IK residual exceeded IK_RESIDUAL_WARN_M
    ik_worst_m: float = 0.0  # largest IK residual of the run, m
    ik_blocked_grasp: bool = False  # a streak happened on the way to a grasp goal
    min_hand_distance_m: float = math.inf
    grasp_hand_distance_m: float = math.nan
    measured_force_n: float = math.nan
    predicted_force_n: float = math.nan
    effort: float = math.nan  # gripper effort command (dimensionless, sim.effort)
    commanded_width_m: float = rm.GRIPPER_STROKE_M
    container_in_tcp_m: FloatArray | None = None  # container centroid in the TCP frame, held
    slipped: bool = False
    dropped: bool = False
    no_contact_frames: int = 0
    waypoints: list[FloatArray] = dataclasses.field(default_factory=list)
    phase_frames: int = 0
    delivery_distance_m: float = math.nan
    delivery_tilt_rad: float = math.nan
    outcome: str = ""
    reason: str = ""  # why the outcome, when it needs saying (EpisodeResult.reason)
    hand_touched: bool = False
    contact_stop: bool = False  # the delivery descent touched a table: hold the arm there
    too_wide: bool = False
    grip_profile_m: FloatArray | None = None  # (z, radius) the pads meet: container frame, m
    tool_rotation: FloatArray | None = None  # commanded tool orientation (None: the approach's)
    tool_rotation_goal: FloatArray | None = None  # the delivery's: the container upright
    placed_force_n: float = math.inf  # container–table force that means "placed", N
    base_radius_m: float = 0.0  # the estimated shape's lowest ring: what it stands on, m
    tip_angle_rad: float = 0.0  # tilt beyond which it falls over rather than back, rad
    velocity_m_s: FloatArray = dataclasses.field(default_factory=lambda: np.zeros(3))
    prev_tcp_m: FloatArray = dataclasses.field(default_factory=lambda: np.zeros(3))
