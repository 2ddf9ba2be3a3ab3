"""The log contract itself: paths unique, units in field names, timelines aligned,
archetypes mapped."""

from __future__ import annotations

import re

import pytest

from replay import schema
from replay.log.keys import JSON_SCHEMA_NAME
from replay.log.mcap_sink import PROTO_OF_KIND
from replay.log.read_rrd import COMPONENT_OF_KIND
from replay.log.validate import ARRAY_COLUMNS

UNIT = re.compile(r"_(m|rad|n|kg|ml|s|hz|1)$")


def test_paths_unique_and_lowercase() -> None:
    paths = [e.path for e in schema.concrete_entities()]
    assert len(paths) == len(set(paths))
    for p in paths:
        assert re.fullmatch(r"[a-z0-9_/]+", p), p
        assert schema.by_path("/" + p).path == p


def test_vector_fields_carry_units() -> None:
    for e in schema.all_entities():
        if e.kind is schema.Kind.VECTOR:
            assert e.fields, e.path
            for f in e.fields:
                assert UNIT.search(f), (e.path, f)


def test_every_kind_has_both_sinks_and_a_reader() -> None:
    for kind in schema.Kind:
        assert kind in PROTO_OF_KIND or kind in JSON_SCHEMA_NAME, kind
        assert kind in COMPONENT_OF_KIND or kind in ARRAY_COLUMNS, kind


@pytest.mark.parametrize("frame", [0, 1, 2, 29, 30, 299, 12345])
def test_timelines_aligned(frame: int) -> None:
    t = schema.frame_to_ns(frame)
    assert schema.step_to_ns(frame * schema.STEPS_PER_FRAME) == t
    assert schema.ns_to_frame(t) == frame
    for s in range(frame * 8, frame * 8 + 8):
        assert schema.ns_to_frame(schema.step_to_ns(s)) == frame


def test_topic_and_templates() -> None:
    e = schema.entity(schema.HAND_KEYPOINTS_2D, view="view2", side="right")
    assert e.topic == "/world/cameras/view2/hands/right/keypoints"
    assert not e.is_template and schema.HAND_KEYPOINTS_2D.is_template
    with pytest.raises(ValueError, match="bad placeholder"):
        schema.entity(schema.HAND_KEYPOINTS_2D, view="view3", side="left")
    with pytest.raises(ValueError, match="missing placeholder"):
        schema.entity(schema.HAND_KEYPOINTS_2D, view="view1")
    assert len(schema.expand(schema.HAND_KEYPOINTS_2D)) == 4


def test_skeleton_is_a_tree_over_21_keypoints() -> None:
    assert schema.N_HAND_KEYPOINTS == 21 and len(schema.HAND_SKELETON) == 20
    children = [b for _, b in schema.HAND_SKELETON]
    assert sorted(children) == list(range(1, 21))


def test_two_d_content_lives_under_its_camera() -> None:
    cams = {schema.entity(schema.CAMERA, view=v).path for v in schema.VIEWS}
    for e in schema.concrete_entities():
        if e.kind in (schema.Kind.POINTS2D, schema.Kind.BOX2D, schema.Kind.POLYGON2D,
                      schema.Kind.VIDEO, schema.Kind.IMAGE):  # fmt: skip
            assert any(e.path.startswith(c + "/") for c in cams), e.path
