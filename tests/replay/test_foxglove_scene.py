"""Foxglove shows what Rerun shows: the arm as scene primitives posed by the link frames,
a colour on every scene entity and image annotation (tracked, ground-truth and jug masks
differ), decoded independently with the Foxglove schemas stored in the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from replay import schema
from replay.log import RunLog, read_episode
from replay.log.mcap_sink import ROBOT_SCENE_SUFFIX
from replay.schema import Mesh
from tests.logcheck import check_mcap

LINKS = [{"name": "base", "half_size_m": [0.075, 0.075, 0.04], "offset_m": [0, 0, -0.04]},
         {"name": "upper_arm", "half_size_m": [0.2, 0.05, 0.05], "offset_m": [0.2, 0, 0]},
         {"name": "finger_left", "half_size_m": [0.01, 0.005, 0.02], "offset_m": [0, 0, 0.02]}]
MASKS = (schema.CONTAINER_MASK, schema.GT_CONTAINER_MASK, schema.GT_JUG_MASK)


def _write(out: Path) -> Path:
    square = np.array([[10.0, 10.0], [50.0, 10.0], [50.0, 50.0], [10.0, 50.0]])
    with RunLog(out, recording_id="scene", formats=("mcap",)) as log:
        log.log_static(schema.ROBOT_LINK_GEOMETRY, {"links": LINKS})
        log.log_static(schema.SIM_CONTAINER_MESH, Mesh(
            vertices_m=np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]]),
            triangles=np.array([[0, 1, 2]])))  # fmt: skip
        for step in (0, 8):
            poses = np.tile([0.0, 0, 0, 0, 0, 0, 1], (len(LINKS), 1))
            poses[:, 2] = step * 0.01
            log.log(schema.ROBOT_LINKS, poses, step=step)
        for template in MASKS:
            log.log(schema.entity(template, view="view1"), square, frame=0)
        for template in (schema.HAND_KEYPOINTS, schema.HAND_KEYPOINTS_RAW,
                         schema.GT_HAND_KEYPOINTS):  # fmt: skip
            log.log(schema.entity(template, side="left"), np.zeros((21, 3)), frame=0)
    return out / "run.mcap"


def _decoded(path: Path) -> dict[str, list[object]]:
    out: dict[str, list[object]] = {}
    factory = DecoderFactory()
    with open(path, "rb") as fh:
        for sch, channel, message in make_reader(fh).iter_messages():
            if channel.message_encoding == "protobuf":
                decode = factory.decoder_for(channel.message_encoding, sch)
                assert decode is not None, channel.topic
                out.setdefault(channel.topic, []).append(decode(message.data))
    return out


def _rgba(c: object) -> tuple[float, ...]:
    return (c.r, c.g, c.b, c.a)  # type: ignore[attr-defined]


def test_robot_arm_is_a_scene_of_cubes_on_the_link_frames(tmp_path: Path) -> None:
    path = _write(tmp_path)
    check_mcap(path)
    msgs = _decoded(path)
    links = schema.ROBOT_LINKS
    (scene,) = msgs["/" + links.path + ROBOT_SCENE_SUFFIX]
    assert len(scene.entities) == len(LINKS)
    tf = msgs[links.topic][0].transforms
    assert [e.frame_id for e in scene.entities] == [t.child_frame_id for t in tf]
    for entity, link in zip(scene.entities, LINKS, strict=True):
        assert entity.frame_locked
        (cube,) = entity.cubes
        assert [cube.size.x, cube.size.y, cube.size.z] == [2 * h for h in link["half_size_m"]]
        assert [cube.pose.position.x, cube.pose.position.y, cube.pose.position.z] == \
            [float(v) for v in link["offset_m"]]
        assert _rgba(cube.color)[3] > 0
    assert _rgba(scene.entities[0].cubes[0].color) != _rgba(scene.entities[2].cubes[0].color)
    ep = read_episode(path)  # readers skip the viewer-only scene
    assert "world/sim/robot/links/scene" not in ep.channels


def test_every_annotation_and_scene_entity_has_a_colour(tmp_path: Path) -> None:
    msgs = _decoded(_write(tmp_path))
    masks = [_rgba(msgs[schema.entity(t, view="view1").topic][0].points[0].outline_color)
             for t in MASKS]  # fmt: skip
    assert all(c[3] > 0 for c in masks) and len(set(masks)) == 3  # tracked, gt, jug differ
    hands = [_rgba(msgs[schema.entity(t, side="left").topic][0].entities[0].lines[0].color)
             for t in (schema.HAND_KEYPOINTS, schema.HAND_KEYPOINTS_RAW,
                       schema.GT_HAND_KEYPOINTS)]  # fmt: skip
    assert all(c[3] > 0 for c in hands) and len(set(hands)) == 3
    (mesh,) = msgs[schema.SIM_CONTAINER_MESH.topic]
    assert _rgba(mesh.entities[0].triangles[0].color)[3] > 0
