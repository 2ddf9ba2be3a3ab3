"""Foxglove shows what Rerun shows: the arm as scene primitives posed by the link frames,
the tables and the person's body as cubes, the jug as a triangle mesh, a colour on every
scene entity and image annotation (tracked, ground-truth and jug masks differ; tables,
person, jug and containers differ), decoded independently with the Foxglove schemas
stored in the file; the .rrd draws the same boxes and meshes in the same colours."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from replay import schema
from replay.jug import jug_mesh
from replay.log import RunLog, read_episode
from replay.log.mcap_sink import ROBOT_SCENE_SUFFIX
from replay.log.palette import color_of, rgba8
from replay.schema import Mesh
from tests.logcheck import check_mcap

LINKS = [{"name": "base", "half_size_m": [0.075, 0.075, 0.04], "offset_m": [0, 0, -0.04]},
         {"name": "upper_arm", "half_size_m": [0.2, 0.05, 0.05], "offset_m": [0.2, 0, 0]},
         {"name": "finger_left", "half_size_m": [0.01, 0.005, 0.02], "offset_m": [0, 0, 0.02]}]
MASKS = (schema.CONTAINER_MASK, schema.GT_CONTAINER_MASK, schema.GT_JUG_MASK)
TABLES = np.array([[0.0, -0.2, -0.3125, 0.6, 0.4, 0.3125, 0, 0, 0, 1],
                   [0.55, 0.4, -0.3125, 0.2, 0.2, 0.3125, 0, 0, 0, 1]])
BODY = np.array([[0.0, -0.66, 0.05, 0.19, 0.11, 0.36, 0, 0, 0, 1],
                 [0.0, -0.66, 0.56, 0.095, 0.095, 0.095, 0, 0, 0, 1],
                 [-0.2, -0.5, 0.2, 0.036, 0.036, 0.13, 0.0, 0.38268343, 0.0, 0.92387953],
                 [-0.2, -0.4, 0.0, 0.03, 0.03, 0.14, 0, 0, 0, 1],
                 [np.nan] * 10, [np.nan] * 10])  # the right hand never seen: no right arm


def _write(out: Path, formats: tuple[str, ...] = ("mcap",)) -> Path:
    square = np.array([[10.0, 10.0], [50.0, 10.0], [50.0, 50.0], [10.0, 50.0]])
    with RunLog(out, recording_id="scene", formats=formats) as log:
        log.log_static(schema.ROBOT_LINK_GEOMETRY, {"links": LINKS})
        log.log_static(schema.SIM_TABLES, TABLES)
        log.log_static(schema.GT_JUG_MESH, jug_mesh())
        log.log(schema.GT_JUG_POSE, [0.3, -0.1, 0.075, 0, 0, 0, 1], frame=0)
        for frame in (0, 1):
            body = BODY.copy()
            body[3, 2] += 0.01 * frame
            log.log(schema.SIM_PERSON, body, frame=frame)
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


def test_tables_person_and_jug_are_scene_primitives(tmp_path: Path) -> None:
    path = _write(tmp_path)
    msgs = _decoded(path)
    (tables,) = msgs[schema.SIM_TABLES.topic]
    (entity,) = tables.entities
    assert entity.frame_id == "world" and entity.id == schema.SIM_TABLES.path
    assert [[c.pose.position.x, c.pose.position.y, c.pose.position.z] for c in entity.cubes] \
        == TABLES[:, :3].tolist()
    assert [[c.size.x, c.size.y, c.size.z] for c in entity.cubes] == (2 * TABLES[:, 3:6]).tolist()
    bodies = msgs[schema.SIM_PERSON.topic]
    assert len(bodies) == 2  # one per logged frame, the same entity id: each replaces the last
    for update, frame in zip(bodies, (0, 1), strict=True):
        (person,) = update.entities
        assert person.id == schema.SIM_PERSON.path and len(person.cubes) == 4  # NaN rows: none
        forearm = person.cubes[3]
        assert forearm.pose.position.z == BODY[3, 2] + 0.01 * frame
        assert [forearm.size.x, forearm.size.y, forearm.size.z] == (2 * BODY[3, 3:6]).tolist()
    upper = bodies[0].entities[0].cubes[2].pose.orientation
    assert [upper.x, upper.y, upper.z, upper.w] == BODY[2, 6:].tolist()
    (jug,) = msgs[schema.GT_JUG_MESH.topic]
    (jug_entity,) = jug.entities
    assert jug_entity.frame_id == schema.GT_JUG_POSE.path and jug_entity.frame_locked
    (tri,) = jug_entity.triangles
    mesh = jug_mesh()
    assert len(tri.indices) == mesh.triangles.size and len(tri.points) == len(mesh.vertices_m)
    colours = {name: _rgba(c) for name, c in (
        ("tables", entity.cubes[0].color), ("person", bodies[0].entities[0].cubes[0].color),
        ("jug", tri.color))}  # fmt: skip
    (container,) = msgs[schema.SIM_CONTAINER_MESH.topic]
    colours["container"] = _rgba(container.entities[0].triangles[0].color)
    colours["lode"] = color_of(schema.CONTAINER_MESH.path)
    colours["gt container"] = color_of(schema.GT_CONTAINER_POSE.path)
    assert all(c[3] > 0 for c in colours.values())
    assert len({c[:3] for c in colours.values()}) == len(colours), colours
    assert all(_rgba(c.color) == colours["person"] for c in bodies[1].entities[0].cubes)
    # the readers get the exact arrays back (NaN rows too)
    ep = read_episode(path)
    np.testing.assert_array_equal(ep.require(schema.SIM_TABLES).values[0], TABLES)
    np.testing.assert_array_equal(ep.require(schema.SIM_PERSON).values[0], BODY)
    np.testing.assert_array_equal(ep.require(schema.GT_JUG_MESH).values[0].triangles,
                                  mesh.triangles)  # fmt: skip


def _rrd_components(path: Path) -> dict[str, dict[str, list[object]]]:
    """entity path -> component name -> its values, over every chunk of an .rrd."""
    import warnings

    from rerun.chunk import RrdReader

    out: dict[str, dict[str, list[object]]] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for chunk in RrdReader(path).store().stream():
            rb = chunk.to_record_batch()
            entity = rb.schema.metadata.get(b"rerun:entity_path", b"").decode().lstrip("/")
            for name in rb.schema.names:
                if ":" not in name:  # the timelines and row ids
                    continue
                column = rb.column(name).to_pylist()
                out.setdefault(entity, {}).setdefault(name, []).extend(
                    v for v in column if v is not None)  # fmt: skip
    return out


def test_rerun_draws_the_same_boxes_and_meshes_in_the_same_colours(tmp_path: Path) -> None:
    _write(tmp_path, formats=("rrd",))
    comps = _rrd_components(tmp_path / "run.rrd")

    def colour(path: str, name: str) -> int:
        (values,) = {tuple(v) for v in comps[path][name]}
        return int(values[0])

    r, g, b, a = rgba8(color_of(schema.SIM_TABLES.path))
    packed = (r << 24) | (g << 16) | (b << 8) | a
    assert colour(schema.SIM_TABLES.path, "Boxes3D:colors") == packed
    assert len(comps[schema.SIM_TABLES.path]["Boxes3D:half_sizes"][0]) == 2
    assert colour(schema.SIM_PERSON.path, "Boxes3D:colors") != packed
    person = comps[schema.SIM_PERSON.path]["Boxes3D:half_sizes"]
    assert [len(rows) for rows in person] == [4, 4]  # the NaN rows are not drawn
    jug = comps[schema.GT_JUG_MESH.path]
    assert len(jug["Mesh3D:triangle_indices"][0]) == len(jug_mesh().triangles)
    assert len(jug["Mesh3D:vertex_normals"][0]) == len(jug_mesh().vertices_m)
    jug_rgba = colour(schema.GT_JUG_MESH.path, "Mesh3D:albedo_factor")
    r, g, b, a = rgba8(color_of(schema.GT_JUG_MESH.path))
    assert jug_rgba == (r << 24) | (g << 16) | (b << 8) | a
    assert jug_rgba not in (packed, colour(schema.SIM_PERSON.path, "Boxes3D:colors"))
    np.testing.assert_array_equal(read_episode(tmp_path / "run.rrd").require(
        schema.SIM_PERSON).values[1][3, 2], BODY[3, 2] + 0.01)  # fmt: skip
