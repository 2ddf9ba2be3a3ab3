"""Thresholds of the failure detectors (units in the names).

>>> DEFAULT_THRESHOLDS.max_bone_m
0.12
"""

from __future__ import annotations

import dataclasses

from replay.schema import FRAME_RATE_HZ


@dataclasses.dataclass(frozen=True)
class Thresholds:
    """Detector thresholds; every detector takes one (defaults: :data:`DEFAULT_THRESHOLDS`)."""

    # runs and grouping
    min_run_frames: int = 3  # shortest run of bad frames reported
    merge_gap_frames: int = 15  # findings closer than this are merged
    # target switching / contact
    region_gap_m: float = 1e-4  # intervals closer than this count as overlapping
    target_jump_m: float = 0.02  # grasp-target z jump counted as a switch (no intervals logged)
    contact_n: float = 1e-3  # hand contact force counted as a touch
    contact_distance_m: float = 0.0  # robot–hand distance counted as a touch (clamped at 0)
    # slip / drop
    lost_contact_n: float = 0.05  # container force below this while held = contact lost
    min_lost_s: float = 0.1  # shortest loss of contact reported
    # wrong object
    min_container_overlap_1: float = 0.3  # tracked mask ∩ GT container / tracked mask
    size_jump_ratio_1: float = 2.0  # box area (or aspect) ratio to the recent median
    follows_other_hand_m: float = 0.10  # tracked centroid this close to the non-handing hand...
    away_from_handing_hand_m: float = 0.15  # ...and this far from the handing hand
    centroid_jump_m: float = 0.08  # per frame (2.4 m/s at 30 Hz)
    # hand pose
    max_bone_m: float = 0.12
    min_bone_m: float = 0.002
    max_hand_extent_m: float = 0.30
    keypoint_jump_m: float = 0.08  # median keypoint displacement per frame
    missing_fraction_1: float = 0.5  # a hand with more keypoints missing counts as missing
    swap_ratio_1: float = 0.5  # cross-assignment this much cheaper than keeping sides = swap
    # robot collisions (robot links against the tables or the person's hands)
    robot_contact_n: float = 5.0  # a robot–environment contact above this is a collision
    robot_press_n: float = 50.0  # ...and an error when it presses this hard (protective stop)
    hand_collision_n: float = 1.0  # a robot–hand contact above this is a collision (error)
    # perception–simulation mismatch
    hand_container_far_m: float = 0.20  # container centroid to the closest hand keypoint
    handover_window_frames: int = FRAME_RATE_HZ  # frames before the grasp (or the end): 1 s


DEFAULT_THRESHOLDS = Thresholds()
