"""The Foxglove layout shipped with the product (``replay/foxglove_layout.json``).

It arranges what the Rerun blueprint (:mod:`replay.log.blueprint`) does: left, the 3D
scene (the arm, the tables, the person's body and hands, the containers, the jug) above
the two camera views (video with the tracked and ground-truth masks, the
boxes and the 2D hand keypoints as annotations); right, plots of the scores, contact
forces, robot–hand distance, joints and gripper, and the event log. Topics come from
:mod:`replay.schema`, so a renamed entity cannot leave the layout behind (a test compares
the shipped file with :func:`layout`).

In Foxglove: *Layouts → Import from file…* and pick the JSON (its installed path:
``python -c "import replay.foxglove_layout as f; print(f.LAYOUT_PATH)"``), then open a
``run.mcap`` or a ``--serve-foxglove`` connection.

>>> sorted(layout())
['configById', 'globalVariables', 'layout', 'playbackConfig', 'userNodes']
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from replay import schema
from replay.log.blueprint import SCENE_TARGET_M
from replay.log.keys import WORLD_FRAME
from replay.log.mcap_sink import ROBOT_SCENE_SUFFIX

LAYOUT_PATH = Path(__file__).with_name("foxglove_layout.json")
PLOTS: tuple[tuple[str, schema.Entity], ...] = (
    ("scores", schema.SCORES),
    ("contact forces", schema.CONTACT_FORCES),
    ("robot–hand distance", schema.HAND_DISTANCE),
    ("joints", schema.ROBOT_JOINTS),
    ("gripper", schema.GRIPPER),
)
"""The time-series panels, in the blueprint's order."""


def _image_panel(view: str) -> dict[str, Any]:
    annotations = [schema.entity(t, view=view).topic
                   for t in (schema.CONTAINER_MASK, schema.CONTAINER_BOX,
                             schema.GT_CONTAINER_MASK, schema.GT_JUG_MASK)]  # fmt: skip
    annotations += [schema.entity(schema.HAND_KEYPOINTS_2D, view=view, side=s).topic
                    for s in schema.SIDES]  # fmt: skip
    return {
        "foxglovePanelTitle": view,
        "imageMode": {
            "imageTopic": schema.entity(schema.CAMERA_VIDEO, view=view).topic,
            "calibrationTopic": schema.entity(schema.CAMERA, view=view).topic,
            "annotations": {topic: {"visible": True} for topic in annotations},
        },
    }


def _scene_panel() -> dict[str, Any]:
    scenes = [schema.ROBOT_LINKS.topic + ROBOT_SCENE_SUFFIX, schema.SIM_TABLES.topic,
              schema.SIM_PERSON.topic, schema.SIM_CONTAINER_MESH.topic,
              schema.CONTAINER_MESH.topic, schema.GT_JUG_MESH.topic,
              schema.SAFE_REGION_POINTS.topic, schema.GRASP_TARGET.topic]  # fmt: skip
    scenes += [schema.entity(t, side=s).topic for t in (schema.SIM_HAND_KEYPOINTS,
                                                       schema.HAND_KEYPOINTS,
                                                       schema.GT_HAND_KEYPOINTS)
               for s in schema.SIDES]  # fmt: skip
    return {
        "foxglovePanelTitle": "scene",
        "followTf": WORLD_FRAME,
        "followMode": "follow-none",
        "scene": {"enableStats": False, "transforms": {"showLabel": False, "axisScale": 0.3}},
        "cameraState": {"distance": 1.8, "perspective": True, "phi": 60, "thetaOffset": 45,
                        "target": list(SCENE_TARGET_M), "targetOffset": [0, 0, 0],
                        "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01,
                        "far": 100},  # fmt: skip
        "topics": {topic: {"visible": True} for topic in scenes},
    }


def _plot_panel(title: str, entity: schema.Entity) -> dict[str, Any]:
    return {
        "foxglovePanelTitle": title,
        "paths": [{"value": f"{entity.topic}.{field}", "enabled": True,
                   "timestampMethod": "receiveTime", "label": field}
                  for field in entity.fields],  # fmt: skip
        "showLegend": True,
        "legendDisplay": "floating",
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
    }


def _split(items: list[Any], direction: str) -> Any:
    """A mosaic tree of ``items`` in equal shares along ``direction`` ("row"/"column")."""
    if len(items) == 1:
        return items[0]
    rest = _split(items[1:], direction)
    return {"first": items[0], "second": rest, "direction": direction,
            "splitPercentage": round(100 / len(items), 2)}  # fmt: skip


def layout() -> dict[str, Any]:
    """The layout as Foxglove's JSON structure: panel configs by id and the mosaic tree."""
    config: dict[str, Any] = {"3D!scene": _scene_panel()}
    cameras = []
    for view in schema.VIEWS:
        config[f"Image!{view}"] = _image_panel(view)
        cameras.append(f"Image!{view}")
    plots = []
    for i, (title, entity) in enumerate(PLOTS):
        config[f"Plot!{i}"] = _plot_panel(title, entity)
        plots.append(f"Plot!{i}")
    config["Log!events"] = {"foxglovePanelTitle": "events", "searchTerms": [],
                            "minLogLevel": 1, "topicToRender": schema.EVENTS.topic}  # fmt: skip
    left = {"first": "3D!scene", "second": _split(cameras, "row"), "direction": "column",
            "splitPercentage": 60}  # fmt: skip
    right = _split([*plots, "Log!events"], "column")
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {"first": left, "second": right, "direction": "row", "splitPercentage": 60},
    }


def layout_json() -> str:
    """:func:`layout` as the shipped file's text."""
    return json.dumps(layout(), indent=1, ensure_ascii=False) + "\n"


if __name__ == "__main__":  # regenerate the shipped file: python -m replay.foxglove_layout
    LAYOUT_PATH.write_text(layout_json(), encoding="utf-8")
    print(f"wrote {LAYOUT_PATH}")
