"""MCAP sink: Foxglove well-known protobuf schemas plus JSON-schema channels.

Topic = ``"/" + path``; ``log_time`` = ``publish_time`` = sim_time ns;
``sequence`` = the row's index on its channel. Each channel's metadata holds
``handover.entity`` (the descriptor JSON); a metadata record named
``handover`` (written first) marks the file as ours. Values a Foxglove
message would not keep exactly travel beside it: keypoint arrays (with NaN
and confidences) as ``handover.values`` JSON in the message metadata, the
camera's ``world_from_camera`` as channel metadata (a companion
``<topic>/world_from_camera`` FrameTransform channel is for viewers only).
A VECTOR message is JSON ``{"exact_f64le_hex": "<hex>", "<field>": <number>, ...}``:
the numbers for any JSON tool (Foxglove plots them), and first, at a fixed
offset, the same row as little-endian float64 in hex, which the reader
decodes for a whole channel in one vectorised step instead of parsing
thousands of JSON numbers.
No wall clock is read, so the same inputs give the same bytes.
"""

from __future__ import annotations

import base64
import functools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import (
    CameraCalibration as FoxgloveCameraCalibration,
)
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.Point2_pb2 import Point2
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import TriangleListPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import CompressionType
from mcap_protobuf.schema import build_file_descriptor_set

from replay import schema
from replay.arrays import finite_rows
from replay.calibration import CameraCalibration
from replay.log import mcap_wire as wire
from replay.log.encoding import dumps, entity_to_json, event_to_text
from replay.log.keys import (
    CODEC_KEY,
    COMPANION_KEY,
    ENTITY_KEY,
    EXACT_HEX_KEY,
    EXACT_HEX_PREFIX,
    JSON_SCHEMA_NAME,
    MCAP_METADATA_NAME,
    VALUES_KEY,
    WORLD_FRAME,
    WORLD_FROM_CAMERA_KEY,
)
from replay.log.palette import ARM_COLOR, GRIPPER_COLOR, RGBA, color_of
from replay.log.validate import image_format, nan_to_none
from replay.schema import Entity, Event, Kind, Mesh

CHUNK_SIZE = 4 * 1024 * 1024
LIGHT, BULK, HEAVY = 0, 1, 2
"""Chunk groups: each flush writes the light (scalars, text, poses), bulk (clouds,
keypoints, link poses) and heavy (video, images) messages into separate chunks,
so reading scalars never decompresses images."""
COMPRESSION_OF_GROUP = (CompressionType.LZ4, CompressionType.LZ4, CompressionType.NONE)
"""lz4 for the light chunks (scalars read back in ~2.5 ms per episode against ~5 ms with
zstd, at ~1.7× the bytes of a small part of the file) and bulk arrays, none for
already-encoded media."""
GROUP_OF_KIND = {Kind.VIDEO: HEAVY, Kind.IMAGE: HEAVY, Kind.POINTS3D: BULK, Kind.KEYPOINTS3D: BULK,
                 Kind.POINTS2D: BULK, Kind.POLYGON2D: BULK, Kind.POSES: BULK, Kind.MESH: BULK,
                 Kind.BOXES3D: BULK}

PROTO_OF_KIND: dict[Kind, Any] = {
    Kind.POINTS3D: PointCloud,
    Kind.KEYPOINTS3D: SceneUpdate,
    Kind.POINTS2D: ImageAnnotations,
    Kind.BOX2D: ImageAnnotations,
    Kind.POLYGON2D: ImageAnnotations,
    Kind.POSE: FrameTransform,
    Kind.POSES: FrameTransforms,
    Kind.BOXES3D: SceneUpdate,
    Kind.MESH: SceneUpdate,
    Kind.CALIBRATION: FoxgloveCameraCalibration,
    Kind.VIDEO: CompressedVideo,
    Kind.IMAGE: CompressedImage,
    Kind.TEXT: Log,
    Kind.EVENT: Log,
}
_LOG_LEVEL = {"debug": Log.DEBUG, "info": Log.INFO, "warn": Log.WARNING, "error": Log.ERROR}
_XYZ_FIELDS = [
    PackedElementField(name=n, offset=8 * i, type=PackedElementField.FLOAT64)
    for i, n in enumerate("xyz")
]


ROBOT_SCENE_SUFFIX = "/scene"
"""Companion topic of ROBOT_LINKS: one SceneUpdate (at t = 0) of a cube per link, each
frame-locked to its link's frame, so Foxglove's 3D panel moves the boxes with the link
FrameTransforms (readers skip companion channels)."""


def _color_bytes(rgba: RGBA) -> bytes:
    return b"".join(wire.double(i + 1, v) for i, v in enumerate(rgba))


@functools.lru_cache(maxsize=256)
def _path_color_bytes(path: str) -> bytes:
    """The ``foxglove.Color`` payload of an entity's colour (once per path)."""
    return _color_bytes(color_of(path))


_Pending = tuple[int, int, int, Entity | None, object]
"""A buffered message: channel, t_ns, sequence, then (entity, value) to encode at the flush,
or (None, the encoded bytes)."""


def _by_time(item: _Pending) -> int:
    return item[1]


def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)


def frame_id_of(path: str) -> str:
    """The Foxglove frame an entity's geometry is expressed in: its parent pose, else world."""
    parent = path.rsplit("/", 1)[0]
    return parent if parent.endswith("/pose") else WORLD_FRAME


def quaternion_xyzw(rot: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a 3×3 rotation matrix."""
    m = rot
    tr = float(m[0, 0] + m[1, 1] + m[2, 2])
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4)
    i = int(np.argmax(np.diag(m)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-300))
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = s / 4
    q[j] = (m[j, i] + m[i, j]) / s
    q[k] = (m[k, i] + m[i, k]) / s
    q[3] = (m[k, j] - m[j, k]) / s
    return (q[0], q[1], q[2], q[3])


def _json_schema(entity: Entity) -> bytes:
    if entity.kind is Kind.VECTOR:
        props: dict[str, Any] = {EXACT_HEX_KEY: {
            "type": "string", "pattern": "^([0-9a-f]{16})*$",
            "description": "the row exactly: float64 little-endian, 16 hex digits per value "
                           "(NaN kept; the numbers below are the same values, NaN as null)"}}
        props.update({f: {"type": ["number", "null"]} for f in entity.fields or ("values",)})
        if not entity.fields:
            props["values"] = {"type": "array", "items": {"type": ["number", "null"]}}
        body = {"title": "handover.Vector", "type": "object", "properties": props,
                "description": entity.doc}  # fmt: skip
    else:
        body = {"title": "handover.Record", "type": "object", "description": entity.doc}
    return dumps(body).encode()


class McapSink:
    """Writes one ``.mcap`` file; :meth:`close` writes the summary and footer."""

    wall_clock_flush = False  # chunks cut at sim-time marks: the bytes depend on the rows only

    def __init__(self, path: Path, header: dict[str, str], writer: Any = None,
                 mirror: Any = None) -> None:  # fmt: skip
        """``writer`` replaces the file's :class:`~replay.log.mcap_wire.FastWriter` (a live
        sink passes one with the same methods that publishes each message instead);
        ``mirror`` (such a writer) gets every record the file gets as well: a live
        Foxglove server fed from the file's own encoding, each message encoded once."""
        self.path = path
        self._file: IO[bytes] | None = None
        if writer is None:
            self._file = open(path, "wb")  # noqa: SIM115 - closed in close()
            writer = wire.FastWriter(self._file, chunk_size=CHUNK_SIZE,
                                     compression=CompressionType.ZSTD, enable_data_crcs=True)
        self._writer = writer if mirror is None else _Tee(writer, mirror)
        self._writer.start(profile="", library="handover-replay")
        self._writer.add_metadata(MCAP_METADATA_NAME, header)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._codecs: dict[str, str] = {}
        self._groups: dict[int, int] = {}
        self._pending: list[list[_Pending]] = [[], [], []]
        self._children: dict[tuple[str, int], list[bytes]] = {}
        self._vector_templates: dict[str, str] = {}

    # -- registration ---------------------------------------------------------
    def _proto_schema(self, cls: Any) -> int:
        name = cls.DESCRIPTOR.full_name
        if name not in self._schemas:
            data = build_file_descriptor_set(cls).SerializeToString()
            self._schemas[name] = self._writer.register_schema(name, "protobuf", data)
        return self._schemas[name]

    def _channel(self, entity: Entity, extra: dict[str, str] | None = None) -> int:
        channel = self._channels.get(entity.path)
        if channel is not None:
            return channel
        metadata = {ENTITY_KEY: entity_to_json(entity), **(extra or {})}
        if entity.kind in JSON_SCHEMA_NAME:
            schema_id = self._writer.register_schema(
                JSON_SCHEMA_NAME[entity.kind], "jsonschema", _json_schema(entity)
            )
            encoding = "json"
        else:
            schema_id = self._proto_schema(PROTO_OF_KIND[entity.kind])
            encoding = "protobuf"
        new: int = self._writer.register_channel(entity.topic, encoding, schema_id, metadata)
        self._channels[entity.path] = new
        self._groups[new] = GROUP_OF_KIND.get(entity.kind, LIGHT)
        return new

    def _emit(self, channel: int, t_ns: int, data: bytes) -> None:
        seq = self._sequence.get(channel, 0)
        self._sequence[channel] = seq + 1
        self._pending[self._groups.get(channel, LIGHT)].append((channel, t_ns, seq, None, data))

    # -- writing ----------------------------------------------------------------
    def write_static(self, entity: Entity, value: object) -> None:
        """Write a static value at time 0 (or declare a VIDEO entity's codec)."""
        if entity.kind is Kind.VIDEO:
            self._codecs[entity.path] = str(value)
            self._channel(entity, {CODEC_KEY: str(value)})
            return
        extra: dict[str, str] | None = None
        if entity.kind is Kind.CALIBRATION:
            assert isinstance(value, CameraCalibration)
            w = np.asarray(value.world_from_camera)
            extra = {WORLD_FROM_CAMERA_KEY: dumps(w.tolist())}
            self._companion_transform(entity, w)
        self._channel(entity, extra)
        self.write(entity, 0, 0, value)
        if entity.path == schema.ROBOT_LINK_GEOMETRY.path:
            self._robot_scene(value)

    def _robot_scene(self, geometry: object) -> None:
        """The arm as Foxglove scene primitives: a cube per link of ROBOT_LINK_GEOMETRY,
        frame-locked to the link frames ROBOT_LINKS' FrameTransforms pose."""
        try:
            links = list(geometry["links"])  # type: ignore[index]
            boxes = [(str(k.get("name", i)), [float(v) for v in k["half_size_m"]],
                      [float(v) for v in k.get("offset_m", (0.0, 0.0, 0.0))])
                     for i, k in enumerate(links)]  # fmt: skip
        except (KeyError, TypeError, ValueError):
            return  # not the geometry we know how to draw: the record is still logged
        links_path = schema.ROBOT_LINKS.path
        entities = []
        for i, (name, half, offset) in enumerate(boxes):
            rgba = GRIPPER_COLOR if ("gripper" in name or "finger" in name) else ARM_COLOR
            cube = CubePrimitive(
                pose=Pose(position=Vector3(x=offset[0], y=offset[1], z=offset[2]),
                          orientation=Quaternion(w=1.0)),
                size=Vector3(x=2 * half[0], y=2 * half[1], z=2 * half[2]),
                color=Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
            )  # fmt: skip
            entities.append(SceneEntity(timestamp=_stamp(0), frame_id=f"{links_path}/{i:02d}",
                                        id=f"{links_path}/{name}", frame_locked=True,
                                        cubes=[cube]))  # fmt: skip
        schema_id = self._proto_schema(SceneUpdate)
        channel = self._writer.register_channel(
            "/" + links_path + ROBOT_SCENE_SUFFIX, "protobuf", schema_id,
            {COMPANION_KEY: links_path})  # fmt: skip
        self._groups[channel] = BULK
        self._emit(channel, 0, SceneUpdate(entities=entities).SerializeToString())

    def _companion_transform(self, entity: Entity, w: np.ndarray) -> None:
        companion = Entity(entity.path + "/world_from_camera", Kind.POSE, schema.Timeline.STATIC,
                           "viewer-only copy of the camera pose")  # fmt: skip
        schema_id = self._proto_schema(FrameTransform)
        channel = self._writer.register_channel(
            companion.topic, "protobuf", schema_id, {COMPANION_KEY: entity.path}
        )
        x, y, z, qw = quaternion_xyzw(w[:3, :3])
        msg = FrameTransform(
            timestamp=_stamp(0), parent_frame_id=WORLD_FRAME, child_frame_id=entity.path,
            translation=Vector3(x=w[0, 3], y=w[1, 3], z=w[2, 3]),
            rotation=Quaternion(x=x, y=y, z=z, w=qw),
        )  # fmt: skip
        self._emit(channel, 0, msg.SerializeToString())

    def write(self, entity: Entity, frame: int, t_ns: int, value: object) -> None:
        """Buffer one message at ``t_ns``. ``value`` is RunLog's checked copy (arrays,
        records and events are copied, bytes and text immutable), so a caller reusing
        its buffers cannot change what is written.

        It is encoded at the next :meth:`flush`, in one loop with the others: encoding
        between physics steps ran ~2.5× slower than in a loop (cold caches)."""
        self._buffer(entity, t_ns, entity, value)

    def write_encoded_rows(self, entity: Entity, times_ns: Sequence[int],
                           messages: Sequence[bytes]) -> None:  # fmt: skip
        """Buffer messages of one entity already encoded (``messages``, in row order, at
        ``times_ns``: read from another log of this schema, e.g. the rows a branch carries
        over), written as they are."""
        channel = self._channels.get(entity.path)
        if channel is None:
            channel = self._channel(entity)
        seq = self._sequence.get(channel, 0)
        self._sequence[channel] = seq + len(messages)
        self._pending[self._groups[channel]].extend(
            (channel, int(t), seq + i, None, data)
            for i, (t, data) in enumerate(zip(times_ns, messages, strict=True)))

    def _buffer(self, entity: Entity, t_ns: int, to_encode: Entity | None, value: object) -> None:
        """Queue one message of ``entity``'s channel at ``t_ns`` for the next flush
        (``to_encode`` None: ``value`` is the message's bytes already)."""
        channel = self._channels.get(entity.path)
        if channel is None:
            channel = self._channel(entity)
        seq = self._sequence.get(channel, 0)
        self._sequence[channel] = seq + 1
        self._pending[self._groups[channel]].append((channel, t_ns, seq, to_encode, value))

    def flush(self) -> None:
        """Write the buffered messages, one chunk per group, and push them to the file."""
        encode = self._encode
        for index, group in enumerate(self._pending):
            if group:
                add = self._writer.add_message_fast
                group.sort(key=_by_time)  # stable: logging order among equal times
                for channel, t_ns, seq, entity, value in group:
                    data = value if entity is None else encode(entity, t_ns, value)
                    add(channel, t_ns, data, seq)  # type: ignore[arg-type]
                group.clear()
                self._writer.end_chunk(COMPRESSION_OF_GROUP[index])

    @property
    def lingers(self) -> bool:
        """True when closing waits for live clients to receive what is queued (a Foxglove
        server behind the writer): the log closes such a sink last."""
        return bool(getattr(self._writer, "lingers", False))

    def begin_close(self) -> None:
        """Write what is buffered, and let a live writer start handing its clients the rest
        while the other sinks close (:meth:`close` then waits for it)."""
        self.flush()
        begin = getattr(self._writer, "begin_close", None)
        if begin is not None:
            begin()

    def close(self) -> None:
        """Write the summary and footer and close the file (closed even if writing fails)."""
        try:
            self.flush()
            self._writer.finish()  # type: ignore[no-untyped-call]
        finally:
            if self._file is not None:
                self._file.close()

    # -- encoding -----------------------------------------------------------------
    def _encode(self, entity: Entity, t_ns: int, value: object) -> bytes:  # noqa: C901
        kind, path = entity.kind, entity.path
        if kind is Kind.VECTOR:
            arr = np.asarray(value, dtype="<f8")
            template = self._vector_templates.get(path)
            if template is None and entity.fields:  # field names are [a-z0-9_]: no escaping
                if EXACT_HEX_KEY in entity.fields:
                    raise ValueError(f"{path}: field name {EXACT_HEX_KEY!r} is reserved")
                template = (EXACT_HEX_PREFIX.decode() + '%s",'
                            + ",".join(f'"{f}":%r' for f in entity.fields) + "}")  # fmt: skip
                self._vector_templates[path] = template
            hex_row = arr.tobytes().hex()
            if template is None:
                return (EXACT_HEX_PREFIX + hex_row.encode() + b'",'
                        + dumps({"values": nan_to_none(arr)})[1:].encode())  # fmt: skip
            # one format call: %r of a Python float is its repr (the shortest round-trip text)
            text = template % (hex_row, *arr.tolist())
            if "nan" in text:  # rare (allow_nan entities): NaN is JSON null; slow but exact
                texts = ["null" if t == "nan" else t for t in map(repr, arr.tolist())]
                text = template.replace("%r", "%s") % (hex_row, *texts)
            return text.encode()
        if kind is Kind.POSES:
            arr = np.asarray(value)
            children = self._children.get((path, len(arr)))
            if children is None:
                children = [f"{path}/{i:02d}".encode() for i in range(len(arr))]
                self._children[(path, len(arr))] = children
            return wire.frame_transforms(t_ns, WORLD_FRAME, children, arr)
        if kind is Kind.KEYPOINTS3D:
            return _keypoints3d(path, t_ns, np.asarray(value))
        if kind is Kind.BOXES3D:
            return _boxes3d(path, t_ns, np.asarray(value))
        if kind is Kind.POINTS2D:
            return _points2d(path, t_ns, np.asarray(value))
        if kind is Kind.RECORD:
            return dumps(value).encode()
        stamp = _stamp(t_ns)
        msg: Any
        if kind is Kind.TEXT:
            msg = Log(timestamp=stamp, level=Log.INFO, message=str(value), name=path)
        elif kind is Kind.EVENT:
            assert isinstance(value, Event)
            msg = Log(timestamp=stamp, level=_LOG_LEVEL[value.level],
                      message=event_to_text(value), name=path)  # fmt: skip
        elif kind is Kind.VIDEO:
            codec = self._codecs.get(path)
            if codec is None:
                raise ValueError(f"{path}: log_static(entity, codec) before the first sample")
            assert isinstance(value, bytes)
            msg = CompressedVideo(timestamp=stamp, frame_id=path.rsplit("/", 1)[0],
                                  data=value, format=codec)  # fmt: skip
        elif kind is Kind.IMAGE:
            assert isinstance(value, bytes)
            msg = CompressedImage(timestamp=stamp, frame_id=path.rsplit("/", 1)[0],
                                  data=value, format=image_format(value) or "jpeg")  # fmt: skip
        elif kind is Kind.CALIBRATION:
            assert isinstance(value, CameraCalibration)
            k = np.asarray(value.k)
            p = np.hstack([k, np.zeros((3, 1))])
            msg = FoxgloveCameraCalibration(
                timestamp=stamp, frame_id=path, width=value.width_px, height=value.height_px,
                distortion_model="plumb_bob", D=[0.0] * 5, K=k.reshape(-1).tolist(),
                R=np.eye(3).reshape(-1).tolist(), P=p.reshape(-1).tolist(),
            )  # fmt: skip
        elif kind is Kind.MESH:
            assert isinstance(value, Mesh)
            v = np.asarray(value.vertices_m)
            tri = TriangleListPrimitive(
                pose=Pose(orientation=Quaternion(w=1.0)),
                points=[Point3(x=a, y=b, z=c) for a, b, c in v.tolist()],
                indices=np.asarray(value.triangles).reshape(-1).tolist(),
                color=Color(**dict(zip("rgba", color_of(path), strict=True))),
            )
            msg = SceneUpdate(entities=[SceneEntity(timestamp=stamp, frame_id=frame_id_of(path),
                                                    id=path, frame_locked=True,
                                                    triangles=[tri])])  # fmt: skip
        else:
            msg = _encode_array(entity, stamp, np.asarray(value))
        data: bytes = msg.SerializeToString()
        return data


def _boxes3d(path: str, t_ns: int, arr: np.ndarray) -> bytes:
    """SceneUpdate: one entity with a cube per box row (rows with NaN are not drawn), in the
    entity's colour, the exact (N, 10) array in the entity's metadata."""
    shown = finite_rows(arr)
    entity = (wire.field(1, wire.timestamp(t_ns)) + wire.field(2, frame_id_of(path).encode())
              + wire.field(3, path.encode()) + b"\x28\x01" + wire.field(6, _values_kv(arr))
              + wire.repeated_cubes(8, shown, _path_color_bytes(path)))  # fmt: skip
    return wire.field(2, entity)


class _Tee:
    """The writer interface of :class:`McapSink` over two writers: every schema, channel
    and message goes to both (ids are the first's; the second's are mapped)."""

    def __init__(self, first: Any, second: Any) -> None:
        self._first, self._second = first, second
        self._schema_ids: dict[int, int] = {}
        self._channel_ids: dict[int, int] = {}
        self._add_second = second.add_message_fast

    def start(self, profile: str, library: str) -> None:
        """Start both."""
        self._first.start(profile=profile, library=library)
        self._second.start(profile=profile, library=library)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record in both."""
        self._first.add_metadata(name, data)
        self._second.add_metadata(name, data)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register in both; the first's id."""
        sid: int = self._first.register_schema(name, encoding, data)
        self._schema_ids[sid] = self._second.register_schema(name, encoding, data)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:  # fmt: skip
        """Register in both; the first's id."""
        cid: int = self._first.register_channel(topic, message_encoding, schema_id, metadata)
        self._channel_ids[cid] = self._second.register_channel(
            topic, message_encoding, self._schema_ids[schema_id], metadata)  # fmt: skip
        return cid

    def add_message_fast(self, channel_id: int, t_ns: int, data: bytes, sequence: int) -> None:
        """One message to both."""
        self._first.add_message_fast(channel_id, t_ns, data, sequence)
        self._add_second(self._channel_ids[channel_id], t_ns, data, sequence)

    def end_chunk(self, compression: Any) -> None:
        """End the chunk in both."""
        self._first.end_chunk(compression)
        self._second.end_chunk(compression)

    @property
    def lingers(self) -> bool:
        """True when either writer lingers (:attr:`McapSink.lingers`)."""
        return bool(getattr(self._first, "lingers", False) or getattr(self._second, "lingers",
                                                                       False))  # fmt: skip

    def begin_close(self) -> None:
        """:meth:`McapSink.begin_close` of both writers that have it."""
        for writer in (self._first, self._second):
            begin = getattr(writer, "begin_close", None)
            if begin is not None:
                begin()

    def finish(self) -> None:
        """Finish the first (the file's footer), then the second, even if the first fails."""
        try:
            self._first.finish()
        finally:
            self._second.finish()


def _values_kv(arr: np.ndarray) -> bytes:
    """A KeyValuePair payload holding ``arr`` exactly (float64 little-endian, base64)."""
    value = base64.b64encode(np.ascontiguousarray(arr, dtype="<f8").tobytes())
    return wire.field(1, VALUES_KEY.encode()) + wire.field(2, value)


_LINE_LIST = LinePrimitive.LINE_LIST
_BONES = np.array(schema.HAND_SKELETON, dtype=np.int64)


def _keypoints3d(path: str, t_ns: int, arr: np.ndarray) -> bytes:
    """SceneUpdate: the hand skeleton as one LINE_LIST over the keypoints (bones between
    detected keypoints only), the exact array in the entity's metadata."""
    ok = ~np.isnan(arr).any(axis=1)
    bones = _BONES[(len(arr) > _BONES).all(axis=1)]
    bones = bones[ok[bones].all(axis=1)] if len(bones) else bones
    line = (wire.enum(1, _LINE_LIST) + wire.field(2, wire.IDENTITY_POSE) + wire.double(3, 0.004)
            + wire.repeated_point3(5, np.where(ok[:, None], arr, 0.0))
            + wire.field(6, _color_bytes(color_of(path)))
            + wire.packed_fixed32(8, bones.reshape(-1)))  # fmt: skip
    entity = (wire.field(1, wire.timestamp(t_ns)) + wire.field(2, frame_id_of(path).encode())
              + wire.field(3, path.encode()) + b"\x28\x01" + wire.field(6, _values_kv(arr))
              + wire.field(11, line))  # fmt: skip
    return wire.field(2, entity)


def _points2d(path: str, t_ns: int, arr: np.ndarray) -> bytes:
    """ImageAnnotations: detected keypoints as POINTS, the exact (x, y, conf) array in metadata."""
    ok = ~np.isnan(arr[:, :2]).any(axis=1)
    ts = wire.timestamp(t_ns)
    ann = (wire.field(1, ts) + wire.enum(2, PointsAnnotation.POINTS)
           + wire.repeated_point2(3, arr[ok, :2]) + wire.field(4, _color_bytes(color_of(path)))
           + wire.double(7, 4.0))  # fmt: skip
    return wire.field(2, ann) + wire.field(4, _values_kv(arr)) + wire.field(5, ts)


def _encode_array(entity: Entity, stamp: Timestamp, arr: np.ndarray) -> Any:
    kind, path = entity.kind, entity.path
    if kind is Kind.POINTS3D:
        return PointCloud(timestamp=stamp, frame_id=frame_id_of(path),
                          pose=Pose(orientation=Quaternion(w=1.0)), point_stride=24,
                          fields=_XYZ_FIELDS,
                          data=np.ascontiguousarray(arr, dtype="<f8").tobytes())  # fmt: skip
    if kind is Kind.POSE:
        return FrameTransform(
            timestamp=stamp, parent_frame_id=WORLD_FRAME, child_frame_id=path,
            translation=Vector3(x=arr[0], y=arr[1], z=arr[2]),
            rotation=Quaternion(x=arr[3], y=arr[4], z=arr[5], w=arr[6]),
        )  # fmt: skip
    if kind is Kind.BOX2D:
        x0, y0, x1, y1 = arr.tolist()
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    else:  # POLYGON2D
        corners = [(x, y) for x, y in arr.tolist()]
    r, g, b, a = color_of(path)
    ann = PointsAnnotation(timestamp=stamp, type=PointsAnnotation.LINE_LOOP, thickness=2.0,
                           points=[Point2(x=x, y=y) for x, y in corners],
                           outline_color=Color(r=r, g=g, b=b, a=a))  # fmt: skip
    return ImageAnnotations(points=[ann])
