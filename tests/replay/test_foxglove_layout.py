"""The shipped Foxglove layout: the file is what replay.foxglove_layout makes, it has the
structure Foxglove imports (panel configs by "Type!id", a mosaic tree of those ids with
row/column splits), and every topic and plot field it names is one our logs have."""

from __future__ import annotations

import json
from typing import Any

from replay import foxglove_layout, schema
from replay.log.mcap_sink import ROBOT_SCENE_SUFFIX

PANEL_TYPES = {"3D", "Image", "Plot", "Log"}


def _leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) == {"first", "second", "direction", "splitPercentage"}, node
    assert node["direction"] in ("row", "column")
    assert 0 < node["splitPercentage"] < 100
    return _leaves(node["first"]) + _leaves(node["second"])


def _topics() -> dict[str, schema.Entity]:
    out: dict[str, schema.Entity] = {}
    for value in vars(schema).values():
        if isinstance(value, schema.Entity):
            names = {"view": schema.VIEWS, "side": schema.SIDES}
            combos: list[dict[str, str]] = [{}]
            for ph in value.placeholders:
                combos = [{**c, ph: n} for c in combos for n in names[ph]]
            for c in combos:
                e = schema.entity(value, **c) if c else value
                out[e.topic] = e
    return out


def test_shipped_file_is_the_generated_layout() -> None:
    assert foxglove_layout.LAYOUT_PATH.read_text(encoding="utf-8") == \
        foxglove_layout.layout_json(), "regenerate: python -m replay.foxglove_layout"


def test_layout_structure_and_topics() -> None:
    doc = json.loads(foxglove_layout.LAYOUT_PATH.read_text(encoding="utf-8"))
    assert {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"} <= set(doc)
    leaves = _leaves(doc["layout"])
    assert sorted(leaves) == sorted(doc["configById"])  # every panel placed once
    kinds = [p.split("!")[0] for p in leaves]
    assert set(kinds) <= PANEL_TYPES
    assert kinds.count("Image") == 2 and kinds.count("3D") == 1 and kinds.count("Log") == 1
    topics = _topics()
    companion = schema.ROBOT_LINKS.topic + ROBOT_SCENE_SUFFIX
    for pid, cfg in doc["configById"].items():
        kind = pid.split("!")[0]
        if kind == "Image":
            mode = cfg["imageMode"]
            assert topics[mode["imageTopic"]].kind in (schema.Kind.VIDEO, schema.Kind.IMAGE)
            assert topics[mode["calibrationTopic"]].kind is schema.Kind.CALIBRATION
            assert all(topics[t].kind in (schema.Kind.POLYGON2D, schema.Kind.BOX2D,
                                          schema.Kind.POINTS2D)
                       for t in mode["annotations"])  # fmt: skip
        elif kind == "3D":
            assert companion in cfg["topics"]
            assert all(t == companion or t in topics for t in cfg["topics"])
        elif kind == "Plot":
            for path in cfg["paths"]:
                topic, field = path["value"].rsplit(".", 1)
                assert field in topics[topic].fields, path
        else:
            assert topics[cfg["topicToRender"]].kind is schema.Kind.EVENT
    plotted = {doc["configById"][p]["paths"][0]["value"].rsplit(".", 1)[0]
               for p in leaves if p.startswith("Plot")}  # fmt: skip
    assert plotted == {e.topic for _, e in foxglove_layout.PLOTS}  # the blueprint's plots


SCENE_ENTITIES = (schema.SIM_TABLES, schema.SIM_PERSON, schema.GT_JUG_MESH,
                  schema.SIM_CONTAINER_MESH)  # fmt: skip


def test_tables_person_and_jug_are_in_both_3d_views() -> None:
    from replay.log.blueprint import default_blueprint

    scene = json.loads(foxglove_layout.LAYOUT_PATH.read_text(encoding="utf-8"))
    topics = scene["configById"]["3D!scene"]["topics"]
    assert all(topics[e.topic] == {"visible": True} for e in SCENE_ENTITIES)
    left = default_blueprint().root_container.contents[0]
    view = left.contents[0]
    assert type(view).__name__ == "Spatial3DView" and view.contents == "$origin/**"
    assert all(e.path.startswith(f"{view.origin}/") for e in SCENE_ENTITIES)
