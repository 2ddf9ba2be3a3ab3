"""A synthetic recording's ground truth as a run log (``.rrd`` + ``.mcap``) for inspection.

Written beside the ground truth as ``<container>/gt/<stem>.rrd`` and ``.mcap``
through :class:`replay.log.RunLog`: both camera calibrations, the videos'
encoded samples (H.264 or AV1 as written; ``handover view`` gives the viewer
the FFmpeg it needs for H.264), the true
container and jug mask outlines per view, both hands' true 3D keypoints, the
container and jug poses, the true container surface points and
``meta/ground_truth``. Open with ``rerun <stem>.rrd`` or Foxglove.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay import schema
from replay.calibration import CameraCalibration
from replay.dataset import GroundTruth, RecordingPaths
from replay.jug import jug_mesh

NAN_POLYGON = np.full((1, 2), np.nan)


def mask_polygon(mask: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Outer contour (N, 2) px of the largest blob of a mask; a NaN row when empty."""
    import cv2

    if not mask.any():
        return NAN_POLYGON
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)  # fmt: skip
    best = max(contours, key=cv2.contourArea)
    poly = best.reshape(-1, 2).astype(np.float64)
    return poly if poly.shape[0] >= 3 else NAN_POLYGON


def ground_truth_record(row: dict[str, Any]) -> dict[str, Any]:
    """The ``meta/ground_truth`` record of an annotation row."""
    keys = ("container_id", "scenario", "width_top_m", "width_bottom_m", "height_m",
            "capacity_ml", "container_mass_kg", "filling_type", "filling_level",
            "filling_density_g_per_ml", "filling_mass_kg", "mass_kg", "handover_start_frame",
            "handover_hand", "case")  # fmt: skip
    return {k: row[k] for k in keys if k in row}


def write_gt_log(
    rec: RecordingPaths,
    gt: GroundTruth,
    cams: tuple[CameraCalibration, ...],
    row: dict[str, Any],
    codec: str = "h264",
) -> None:
    """Write ``<container>/gt/<stem>.rrd`` and ``.mcap`` for one generated recording."""
    from replay.log import RunLog
    from replay.video_packets import iter_packets

    meta = {"source": "synth", "config": {"case": row.get("case"), "n_frames": gt.n_frames}}
    with RunLog(rec.ground_truth.parent, stem=rec.stem, recording_id=rec.recording_id,
                metadata=meta, seed=None) as log:  # fmt: skip
        log.log_static(schema.META_GROUND_TRUTH, ground_truth_record(row))
        log.log_static(schema.GT_CONTAINER_SHAPE, gt.container_points_m)
        log.log_static(schema.GT_JUG_MESH, jug_mesh())  # drawn at GT_JUG_POSE
        for v, cam in enumerate(cams):
            view = schema.VIEWS[v]
            log.log_static(schema.entity(schema.CAMERA, view=view), cam)
            video = schema.entity(schema.CAMERA_VIDEO, view=view)
            log.log_static(video, codec)
            for frame, data, _key in iter_packets(rec.video(v + 1)):
                log.log(video, data, frame=frame)
        for f in range(gt.n_frames):
            log.log(schema.GT_CONTAINER_POSE, gt.container_pose[f], frame=f)
            log.log(schema.GT_JUG_POSE, gt.jug_pose[f], frame=f)
            for s, side in enumerate(schema.SIDES):
                log.log(schema.entity(schema.GT_HAND_KEYPOINTS, side=side), gt.hands_m[f, s],
                        frame=f)  # fmt: skip
            for v, view in enumerate(schema.VIEWS):
                log.log(schema.entity(schema.GT_CONTAINER_MASK, view=view),
                        mask_polygon(gt.container_masks[f, v]), frame=f)  # fmt: skip
                log.log(schema.entity(schema.GT_JUG_MASK, view=view),
                        mask_polygon(gt.jug_masks[f, v]), frame=f)  # fmt: skip
