"""Rerun sink: writes a ``.rrd`` with a default blueprint, no viewer.

Each kind maps to the archetype of :class:`replay.schema.Kind`; time series
are buffered per entity and sent with ``send_columns`` at each
:meth:`RerunSink.flush`. Besides the viewer archetype every entity carries

* ``Handover:entity`` (static): the entity descriptor JSON, and
* ``Handover:values`` (float64 row, flattened) for array kinds other than
  VECTOR (``Scalars`` are float64 already), ``Handover:json`` for MESH and
  CALIBRATION — so the reader gets back exactly what was logged.

VIDEO entities take their codec with ``log.log_static(video_entity, "av1")``
(or ``"h264"``), logged as a static ``VideoStream`` codec; samples are
``VideoStream:sample`` rows.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr

from replay import schema
from replay.arrays import finite_rows
from replay.calibration import CameraCalibration
from replay.log.blueprint import default_blueprint
from replay.log.encoding import dumps, entity_to_json, event_to_text, value_to_json
from replay.log.keys import COMPONENT_PREFIX, RRD_APP_ID
from replay.log.palette import ARM_COLOR, GRIPPER_COLOR, SEE_THROUGH, color_of, rgba8
from replay.log.validate import image_format
from replay.schema import Entity, Event, Kind, Mesh

HAND_CLASS_ID = 1
LINK_HALF_SIZE_M = 0.03
_LEVELS = {"debug": rr.TextLogLevel.DEBUG, "info": rr.TextLogLevel.INFO,
           "warn": rr.TextLogLevel.WARN, "error": rr.TextLogLevel.ERROR}  # fmt: skip


def _handover(**components: Any) -> rr.DynamicArchetype:
    return rr.DynamicArchetype(COMPONENT_PREFIX, components=components)


def _handover_columns(**components: Any) -> rr.ComponentColumnList:
    # pyarrow arrays pass through without a per-element Python conversion
    arrays = {k: pa.array(v) for k, v in components.items()}
    return rr.DynamicArchetype.columns(COMPONENT_PREFIX, components=arrays)


class RerunSink:
    """Writes one ``.rrd`` file; call :meth:`close` to write the footer."""

    wall_clock_flush = True  # Rerun's cost is per column batch: send few, large ones

    def __init__(self, path: Path, recording_id: str,
                 connect: Callable[[rr.RecordingStream], None] | None = None) -> None:  # fmt: skip
        """``connect`` opens the stream's destination (default: save to ``path``); a live
        sink passes one that spawns or connects to a viewer instead."""
        self.path = path
        self._rec = rr.RecordingStream(RRD_APP_ID, recording_id=recording_id, send_properties=False)
        self._live = connect is not None
        self._closer: threading.Thread | None = None  # a live sink's close, in the background
        self._closer_error: BaseException | None = None
        self._lost = False  # a live viewer that went away: the run goes on without it
        self._mirrors: list[RerunSink] = []  # live sinks whose streams get this one's rows
        self._leader: RerunSink | None = None  # the sink that sends this one's rows
        if connect is None:
            self._rec.save(str(path), default_blueprint=default_blueprint())
        else:
            connect(self._rec)
        self._declared: set[str] = set()
        self._buffers: dict[str, tuple[Entity, list[int], list[int], list[Any]]] = {}
        self._link_boxes: tuple[np.ndarray, np.ndarray] | None = None
        self._rec.log(
            "world",
            rr.AnnotationContext(
                [
                    rr.ClassDescription(
                        info=rr.AnnotationInfo(id=HAND_CLASS_ID, label="hand"),
                        keypoint_annotations=[
                            rr.AnnotationInfo(id=i, label=name)
                            for i, name in enumerate(schema.HAND_KEYPOINT_NAMES)
                        ],
                        keypoint_connections=list(schema.HAND_SKELETON),
                    )
                ]
            ),
            rr.ViewCoordinates.RIGHT_HAND_Z_UP,
            static=True,
        )

    # -- static -----------------------------------------------------------
    def _declare(self, entity: Entity) -> None:
        if entity.path in self._declared:
            return
        self._declared.add(entity.path)
        self._log_static(entity.path, _handover(entity=entity_to_json(entity)))
        if entity.kind is Kind.VECTOR and entity.fields:
            self._log_static(entity.path, rr.SeriesLines(names=list(entity.fields)))
        elif entity.kind is Kind.KEYPOINTS3D:  # 21 names per hand clutter the view: on hover
            self._log_static(entity.path, rr.Points3D.from_fields(show_labels=False))
        elif entity.kind is Kind.POINTS2D:
            self._log_static(entity.path, rr.Points2D.from_fields(show_labels=False))
        elif entity.kind is Kind.BOXES3D:  # colour and fill once; rows send only the boxes
            self._log_static(entity.path, rr.Boxes3D.from_fields(
                colors=[rgba8(color_of(entity.path))], fill_mode=_fill_mode(entity.path)))

    def _streams(self) -> list[rr.RecordingStream]:
        """This sink's stream and those of its mirrors still answering."""
        return [self._rec, *(m._rec for m in self._mirrors if not m._lost)]

    def _log_static(self, path: str, *parts: Any) -> None:
        for rec in self._streams():
            rec.log(path, *parts, static=True)

    def mirror(self, live: RerunSink) -> None:
        """Send every static value and row to the live sink ``live``'s viewer too, each
        batch of columns built once for both; ``live`` then only waits for its viewer and
        closes (a viewer that goes away is dropped as before: this file goes on)."""
        if not live._live or self._live or live._declared or live._buffers or live._leader:
            raise ValueError("mirror: a file sink mirrors a fresh live sink")
        self._mirrors.append(live)
        live._leader = self

    def write_static(self, entity: Entity, value: object) -> None:
        """Log a static value (or a VIDEO entity's codec string)."""
        if self._leader is not None:
            return  # the leader logs it to this sink's stream
        self._declare(entity)
        path, kind = entity.path, entity.kind
        if kind is Kind.VIDEO:
            codec = rr.VideoCodec.AV1 if value == "av1" else rr.VideoCodec.H264
            self._log_static(path, rr.VideoStream(codec=codec))
            return
        parts: list[Any] = []
        if kind is Kind.CALIBRATION:
            assert isinstance(value, CameraCalibration)
            w = np.asarray(value.world_from_camera)
            parts = [
                rr.Pinhole(image_from_camera=np.asarray(value.k),
                           resolution=[value.width_px, value.height_px]),
                rr.Transform3D(translation=w[:3, 3], mat3x3=w[:3, :3]),
                _handover(json=value_to_json(kind, value)),
            ]  # fmt: skip
        elif kind is Kind.MESH:
            assert isinstance(value, Mesh)
            v, t = np.asarray(value.vertices_m), np.asarray(value.triangles)
            parts = [
                rr.Mesh3D(vertex_positions=v, triangle_indices=t,
                          vertex_normals=vertex_normals(v, t),
                          albedo_factor=rgba8(color_of(path))),
                _handover(json=value_to_json(kind, value)),
            ]  # fmt: skip
        elif kind is Kind.RECORD:
            parts = [rr.TextDocument(dumps(value), media_type="text/plain")]
            if path == schema.ROBOT_LINK_GEOMETRY.path:
                self._link_boxes = link_boxes(value)
                self._link_colors(value)
        elif kind is Kind.TEXT:
            parts = [rr.TextLog(str(value))]
        elif kind is Kind.VECTOR:
            parts = [rr.Scalars(np.asarray(value))]
        elif kind is Kind.IMAGE:
            assert isinstance(value, bytes)
            parts = [rr.EncodedImage(contents=value, media_type=_media_type(value))]
        elif kind is Kind.EVENT:
            assert isinstance(value, Event)
            parts = [rr.TextLog(event_to_text(value), level=_LEVELS[value.level])]
        else:
            arr = np.asarray(value)
            parts = [*self._array_archetype(entity, arr), _handover(values=arr.reshape(-1))]
        self._log_static(path, *parts)

    def _link_colors(self, geometry: object) -> None:
        """The arm's boxes solid, in the colours Foxglove draws them with (logged once,
        static: the 240 Hz rows carry only the boxes)."""
        try:
            names = [str(link.get("name", "")) for link in geometry["links"]]  # type: ignore[index]
        except (KeyError, TypeError, AttributeError):
            return
        colors = [rgba8(GRIPPER_COLOR if ("gripper" in n or "finger" in n) else ARM_COLOR)
                  for n in names]  # fmt: skip
        self._log_static(schema.ROBOT_LINKS.path, rr.Boxes3D.from_fields(
            colors=colors, fill_mode=rr.components.FillMode.Solid))

    def _array_archetype(self, entity: Entity, arr: np.ndarray) -> list[Any]:
        kind = entity.kind
        if kind in (Kind.POINTS3D, Kind.KEYPOINTS3D):
            if kind is Kind.KEYPOINTS3D:
                return [rr.Points3D(arr, class_ids=HAND_CLASS_ID, keypoint_ids=range(len(arr)))]
            return [rr.Points3D(arr)]
        if kind is Kind.POSES:
            return [rr.Boxes3D(centers=arr[:, :3], quaternions=arr[:, 3:],
                               half_sizes=[LINK_HALF_SIZE_M] * 3)]  # fmt: skip
        if kind is Kind.POSE:
            return [rr.Transform3D(translation=arr[:3], quaternion=rr.Quaternion(xyzw=arr[3:]))]
        if kind is Kind.BOXES3D:
            shown = finite_rows(arr)
            return [rr.Boxes3D(centers=shown[:, :3], half_sizes=shown[:, 3:6],
                               quaternions=shown[:, 6:], colors=[rgba8(color_of(entity.path))],
                               fill_mode=_fill_mode(entity.path))]  # fmt: skip
        return []

    # -- time series --------------------------------------------------------
    def write(self, entity: Entity, frame: int, t_ns: int, value: object) -> None:
        """Buffer one row; it is sent at the next :meth:`flush`."""
        if self._lost or self._leader is not None:
            return
        if entity.path not in self._declared:
            self._declare(entity)
        buf = self._buffers.get(entity.path)
        if buf is None:
            buf = self._buffers[entity.path] = (entity, [], [], [])
        buf[1].append(frame)
        buf[2].append(t_ns)
        buf[3].append(value)

    def flush(self, wait: bool | None = None) -> None:
        """Send every buffered row as columns and push them to the file; to a viewer they
        go on in the background (``wait``: block until it has them, by default only for a
        file). A viewer that stops answering is dropped with a warning, the run and its
        files go on."""
        if self._lost:
            return
        self._send_buffers()
        if not self._live:
            self._rec.flush()
            return
        if not wait:
            return
        try:
            self._rec.flush()
        except RuntimeError as exc:  # the gRPC client gave up on the viewer
            self._lost = True
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            print(f"live: the Rerun viewer stopped answering ({first}); the run goes on "
                  "and its files are complete", file=sys.stderr, flush=True)  # fmt: skip

    @property
    def lingers(self) -> bool:
        """True for a live sink: closing waits for the viewer to have every row, which
        :meth:`begin_close` starts in the background (the log closes such a sink last)."""
        return self._live

    def _send_buffers(self) -> None:
        """Send the buffered rows as columns (to the mirrors' streams too)."""
        for entity, frames, times, values in self._buffers.values():
            if frames:
                self._send(entity, frames, times, values)
        self._buffers.clear()

    def begin_close(self) -> None:
        """A live sink: send what is buffered and let the viewer take it in while the other
        sinks close (:meth:`close` waits for it). A file sink with mirrors: send what is
        buffered (the mirrors close after it has their last rows)."""
        if not self._live:
            self._send_buffers()
            return
        if self._closer is not None:
            return
        self.flush(wait=False)
        self._closer = threading.Thread(target=self._finish, name="rerun-live-close",
                                        daemon=True)  # fmt: skip
        self._closer.start()

    def _finish(self) -> None:
        try:
            self._finish_now()
        except BaseException as exc:  # noqa: BLE001 - raised again by close()
            self._closer_error = exc

    def _finish_now(self) -> None:
        try:
            self.flush(wait=True)
        finally:
            if not self._lost:
                self._rec.disconnect()

    def close(self) -> None:
        """Flush and write the footer (the footer is written even if the flush fails); a
        live sink disconnects once its viewer has every row."""
        if self._closer is None:
            self._finish_now()
            return
        self._closer.join()
        if self._closer_error is not None:
            raise self._closer_error

    def _send(self, entity: Entity, frames: list[int], times: list[int], values: list[Any]) -> None:
        n = len(frames)
        indexes = [
            rr.TimeColumn("frame", sequence=np.asarray(frames, dtype=np.int64)),
            rr.TimeColumn("sim_time", duration=np.asarray(times, dtype=np.int64).astype("m8[ns]")),
        ]
        boxes = self._link_boxes if entity.path == schema.ROBOT_LINKS.path else None
        columns = list(_columns(entity, values, n, boxes))
        for rec in self._streams():
            rec.send_columns(entity.path, indexes=indexes, columns=columns)


def _fill_mode(path: str) -> rr.components.FillMode:
    """Solid boxes, or a see-through fill with the edges for :data:`palette.SEE_THROUGH`."""
    if any(key in path for key in SEE_THROUGH):
        return rr.components.FillMode.TransparentFillMajorWireframe
    return rr.components.FillMode.Solid


def _media_type(data: bytes) -> str:
    return "image/png" if image_format(data) == "png" else "image/jpeg"


def link_boxes(geometry: object) -> tuple[np.ndarray, np.ndarray] | None:
    """(half sizes (L, 3), offsets (L, 3)) in m from a ROBOT_LINK_GEOMETRY record, or None."""
    try:
        links = geometry["links"]  # type: ignore[index]
        half = np.array([link["half_size_m"] for link in links], dtype=np.float64)
        offset = np.array([link.get("offset_m", (0, 0, 0)) for link in links], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        return None
    return (half, offset) if half.ndim == 2 and half.shape[1:] == (3,) == offset.shape[1:] else None


def vertex_normals(vertices_m: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit vertex normals (V, 3) of a triangle mesh: the area-weighted sum of the normals
    of the triangles around each vertex (zero for a vertex on none), for Rerun's shading."""
    v = np.asarray(vertices_m, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    out = np.zeros_like(v)
    if len(t):
        face = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
        for k in range(3):
            np.add.at(out, t[:, k], face)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    unit: np.ndarray = np.divide(out, norm, out=np.zeros_like(out), where=norm > 0)
    return unit


def rotate(q_xyzw: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (N, 3) by unit quaternions (N, 4) x, y, z, w."""
    u, w = q_xyzw[:, :3], q_xyzw[:, 3:]
    t = 2.0 * np.cross(u, v)
    out: np.ndarray = v + w * t + np.cross(u, t)
    return out


def _columns(entity: Entity, values: list[Any], n: int,  # noqa: C901
             boxes: tuple[np.ndarray, np.ndarray] | None = None) -> list[Any]:  # fmt: skip
    kind = entity.kind
    if kind is Kind.VECTOR:
        return [*rr.Scalars.columns(scalars=np.stack(values))]
    if kind is Kind.TEXT:
        return [*rr.TextLog.columns(text=values)]
    if kind is Kind.EVENT:
        return [*rr.TextLog.columns(text=[event_to_text(e) for e in values],
                                     level=[_LEVELS[e.level] for e in values])]  # fmt: skip
    if kind is Kind.RECORD:
        return [*rr.TextDocument.columns(text=[dumps(v) for v in values],
                                         media_type=["text/plain"] * n)]  # fmt: skip
    if kind is Kind.VIDEO:
        return [*rr.VideoStream.columns(sample=values)]
    if kind is Kind.IMAGE:
        return [*rr.EncodedImage.columns(blob=values, media_type=[_media_type(v) for v in values])]
    if kind in (Kind.MESH, Kind.CALIBRATION):
        return [*_handover_columns(json=[value_to_json(kind, v) for v in values])]
    arrays = [np.asarray(v) for v in values]
    lengths = [len(a) for a in arrays]
    flat = np.concatenate([a.reshape(-1) for a in arrays])
    raw = _handover_columns(values=flat).partition([a.size for a in arrays])
    if kind is Kind.POSE:
        stacked = np.stack(arrays)
        ok = ~np.isnan(stacked).any(axis=1)
        good = stacked[ok]
        tf = rr.Transform3D.columns(translation=good[:, :3], quaternion=good[:, 3:])
        return [*tf.partition(ok.astype(np.int64).tolist()), *raw]
    rows = np.concatenate(arrays) if arrays else np.zeros((0, 3))
    if kind is Kind.POINTS3D:
        view = rr.Points3D.columns(positions=rows).partition(lengths)
    elif kind is Kind.KEYPOINTS3D:
        view = rr.Points3D.columns(
            positions=rows,
            class_ids=np.full(len(rows), HAND_CLASS_ID),
            keypoint_ids=np.concatenate([np.arange(k) for k in lengths]),
        ).partition(lengths)
    elif kind is Kind.POINTS2D:
        view = rr.Points2D.columns(
            positions=rows[:, :2],
            class_ids=np.full(len(rows), HAND_CLASS_ID),
            keypoint_ids=np.concatenate([np.arange(k) for k in lengths]),
        ).partition(lengths)
    elif kind is Kind.BOX2D:
        xyxy = np.stack(arrays)
        view = rr.Boxes2D.columns(centers=(xyxy[:, :2] + xyxy[:, 2:]) / 2,
                                  half_sizes=np.abs(xyxy[:, 2:] - xyxy[:, :2]) / 2)
    elif kind is Kind.POLYGON2D:
        view = rr.LineStrips2D.columns(
            strips=[np.vstack([a, a[:1]]) if len(a) else a.reshape(0, 2) for a in arrays]
        )
    elif kind is Kind.BOXES3D:
        ok = [np.isfinite(a).all(axis=1) for a in arrays]  # rows with NaN are not drawn
        shown = rows.reshape(-1, 10)[np.concatenate(ok)] if ok else np.zeros((0, 10))
        view = rr.Boxes3D.columns(centers=shown[:, :3], half_sizes=shown[:, 3:6],
                                  quaternions=shown[:, 6:]).partition([int(k.sum()) for k in ok])
    elif kind is Kind.POSES:
        half = np.full((len(rows), 3), LINK_HALF_SIZE_M)
        centers = rows[:, :3]
        if boxes is not None and all(k == len(boxes[0]) for k in lengths):
            half = np.tile(boxes[0], (len(lengths), 1))
            centers = centers + rotate(rows[:, 3:], np.tile(boxes[1], (len(lengths), 1)))
        view = rr.Boxes3D.columns(
            centers=centers, quaternions=rows[:, 3:], half_sizes=half,
        ).partition(lengths)  # fmt: skip
    else:  # pragma: no cover
        raise AssertionError(kind)
    return [*view, *raw]
