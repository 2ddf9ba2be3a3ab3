"""The default Rerun blueprint a ``.rrd`` opens with.

Left: the 3D scene (``world``) above the two camera views (images with
masks, boxes and 2D keypoints drawn on them). Right: time series of scores,
contact forces, robot–hand distance, joints and gripper, and the event log.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from replay import schema

SCENE_EYE_M = (1.15, -0.95, 0.75)
"""Where the 3D view's camera starts, world m: beside the handover table, above it, the
person on the left and the robot on the right."""
SCENE_TARGET_M = (0.05, 0.0, 0.1)
"""What it looks at, world m: just above the table top between the person and the robot."""


def default_blueprint() -> rrb.Blueprint:
    """Blueprint: 3D scene, both camera views, time series and the event log."""
    cameras = [
        rrb.Spatial2DView(name=view, origin=schema.entity(schema.CAMERA, view=view).path)
        for view in schema.VIEWS
    ]
    series = [
        rrb.TimeSeriesView(name=name, origin=entity.path)
        for name, entity in (
            ("scores", schema.SCORES),
            ("contact forces", schema.CONTACT_FORCES),
            ("robot–hand distance", schema.HAND_DISTANCE),
            ("joints", schema.ROBOT_JOINTS),
            ("gripper", schema.GRIPPER),
        )
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="scene", origin="world", eye_controls=rrb.EyeControls3D(
                    position=SCENE_EYE_M, look_target=SCENE_TARGET_M, eye_up=(0.0, 0.0, 1.0))),
                rrb.Horizontal(*cameras),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                *series,
                rrb.TextLogView(name="events", origin=schema.EVENTS.path),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )
