"""Read an ``.mcap`` written by :class:`replay.log.mcap_sink.McapSink` into an Episode.

With a footer, the summary section (channels + chunk indexes, see
:mod:`replay.log.mcap_index`) is used so only the chunks holding the
requested channels are read and decompressed; without one (writer killed),
records are streamed from the start and the complete prefix kept. VECTOR
channels are decoded from the exact hex row each message starts with, the
whole channel in one vectorised step (:func:`exact_vectors`), falling back to
parsing the JSON numbers for files without it. Foxglove messages are decoded
with the protobuf classes of ``foxglove_schemas_protobuf``; exact arrays come
from the ``handover.values`` metadata where a message alone would lose them.
"""

from __future__ import annotations

import base64
import json
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import (
    CameraCalibration as FoxgloveCameraCalibration,
)
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.CompressedVideo_pb2 import CompressedVideo
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.exceptions import McapError
from mcap.records import Channel as McapChannel
from mcap.records import Message, Metadata
from mcap.stream_reader import StreamReader
from numpy.lib.stride_tricks import sliding_window_view

from replay.calibration import from_world_from_camera
from replay.errors import LogReadError
from replay.log.encoding import entity_from_json, event_from_text
from replay.log.keys import (
    CODEC_KEY,
    ENTITY_KEY,
    EXACT_HEX_PREFIX,
    MCAP_METADATA_NAME,
    VALUES_KEY,
    WORLD_FROM_CAMERA_KEY,
)
from replay.log.mcap_index import (
    Located,
    check_data_crc,
    indexed_messages,
    parse_summary,
    read_metadata,
    summary_start,
)
from replay.log.read_common import Rows, build_channel, check_header, read_hint, select
from replay.log.validate import none_to_nan
from replay.log_contents import Channel, Episode
from replay.schema import FRAME_RATE_HZ, META_RUN, NS_PER_S, Entity, Event, Kind, Mesh

_LEVEL = {Log.DEBUG: "debug", Log.INFO: "info", Log.WARNING: "warn", Log.ERROR: "error"}


def read_mcap(
    path: Path, wanted: set[str] | None, include_heavy: bool, allow_truncated: bool,
    exclude: frozenset[str] = frozenset(),
) -> Episode:
    """See :func:`replay.log.read.read_episode`."""
    summary = summary_start(path)
    if summary is not None and include_heavy:
        check_data_crc(path, summary[0])  # everything is read anyway: check every byte
    if summary is None and not allow_truncated:
        raise LogReadError(f"{path}: truncated .mcap (no footer: the writer was killed?); "
                           f"{read_hint()}")  # fmt: skip
    try:
        if summary is not None:
            return _read_indexed(path, *summary, wanted, include_heavy, exclude=exclude)
        return _read_stream(path, wanted, include_heavy, exclude)
    except LogReadError:
        raise
    except Exception as exc:  # noqa: BLE001 - any decoder failure is a corrupt file
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise LogReadError(f"{path}: corrupt .mcap ({msg[:200]})") from None


def _header(path: Path, metadata: list[Metadata]) -> None:
    ours = [m for m in metadata if m.name == MCAP_METADATA_NAME]
    if not ours:
        raise LogReadError(
            f"{path}: an MCAP file but not a handover run log (no '{MCAP_METADATA_NAME}' metadata)"
        )
    check_header(path, ours[-1].metadata)


def _entities(channels: dict[int, McapChannel]) -> dict[int, Entity]:
    out: dict[int, Entity] = {}
    for cid, ch in channels.items():
        text = ch.metadata.get(ENTITY_KEY)
        if text:
            out[cid] = entity_from_json(text)
    return out


def read_mcap_messages(path: Path) -> tuple[Episode, dict[str, list[bytes]]]:
    """:func:`read_mcap` of a complete ``.mcap``, every entity (media too), and per entity
    its encoded messages in the order of the episode's rows (time, then logging order): the
    bytes a log that carries rows over writes as they are (``RunLog.log_encoded_rows``)."""
    summary = summary_start(path)
    if summary is None:  # truncated: read_mcap says so in one line
        return read_mcap(path, None, True, False), {}
    check_data_crc(path, summary[0])
    messages: dict[str, list[bytes]] = {}
    try:
        ep = _read_indexed(path, *summary, None, True, messages)
    except LogReadError:
        raise
    except Exception as exc:  # noqa: BLE001 - any decoder failure is a corrupt file
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise LogReadError(f"{path}: corrupt .mcap ({msg[:200]})") from None
    return ep, messages


def _read_indexed(
    path: Path, start: int, section: bytes, wanted: set[str] | None, include_heavy: bool,
    messages: dict[str, list[bytes]] | None = None, exclude: frozenset[str] = frozenset(),
) -> Episode:  # fmt: skip
    if not start:
        raise LogReadError(f"{path}: corrupt .mcap (no summary section)")
    summary = parse_summary(start, section)
    with path.open("rb") as fh:
        _header(path, [read_metadata(fh, *at) for at in summary.metadata_offsets])
        by_id = _entities(summary.channels)
        chosen = select({e.path: e for e in by_id.values()}, wanted, include_heavy, exclude)
        # meta/run is always read: it is the episode's metadata.
        read_paths = {e.path for e in chosen} | {META_RUN.path}
        ids = {cid for cid, e in by_id.items() if e.path in read_paths}
        raw = indexed_messages(fh, summary.chunk_indexes, ids)
        rows = _decode_all(by_id, summary.channels, read_paths, raw)
    if messages is not None:
        for cid, located in raw.items():
            t = np.concatenate(located.times) if located.times else np.zeros(0, np.int64)
            seqs = np.concatenate(located.seqs) if located.seqs else np.zeros(0, np.int64)
            payloads = located.payloads()
            messages[by_id[cid].path] = [payloads[i] for i in np.lexsort((seqs, t)).tolist()]
    return _episode(path, by_id, summary.channels, chosen, rows, truncated=False)


def _read_stream(path: Path, wanted: set[str] | None, include_heavy: bool,
                 exclude: frozenset[str] = frozenset()) -> Episode:  # fmt: skip
    channels: dict[int, McapChannel] = {}
    metadata: list[Metadata] = []
    raw: list[tuple[McapChannel, Message]] = []
    with path.open("rb") as fh:
        records: Iterator[Any] = StreamReader(fh, validate_crcs=True).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except (McapError, EOFError, ValueError, OSError, KeyError, IndexError, struct.error):
                break  # the incomplete tail of a killed writer
            if isinstance(record, McapChannel):
                channels[record.id] = record
            elif isinstance(record, Metadata):
                metadata.append(record)
            elif isinstance(record, Message) and record.channel_id in channels:
                raw.append((channels[record.channel_id], record))
    _header(path, metadata)
    by_id = _entities(channels)
    chosen = select({e.path: e for e in by_id.values()}, wanted, include_heavy, exclude)
    read_paths = {e.path for e in chosen} | {META_RUN.path}
    rows = _collect(by_id, channels, read_paths, iter(raw))
    return _episode(path, by_id, channels, chosen, rows, truncated=True)


def _collect(
    by_id: dict[int, Entity],
    channels: dict[int, McapChannel],
    read_paths: set[str],
    messages: Iterator[tuple[McapChannel, Message]],
) -> dict[str, Rows]:
    raw: dict[int, tuple[list[int], list[int], list[bytes]]] = {}
    for channel, msg in messages:
        entity = by_id.get(channel.id)
        if entity is None or entity.path not in read_paths:
            continue
        times, seqs, datas = raw.setdefault(channel.id, ([], [], []))
        times.append(msg.log_time)
        seqs.append(msg.sequence)
        datas.append(msg.data)
    located: dict[int, Located] = {}
    for cid, (times, seqs, datas) in raw.items():
        located.setdefault(cid, Located()).add_payloads(times, seqs, datas)
    return _decode_all(by_id, channels, read_paths, located)


def _decode_all(
    by_id: dict[int, Entity],
    channels: dict[int, McapChannel],
    read_paths: set[str],
    raw: dict[int, Located],
) -> dict[str, Rows]:
    rows: dict[str, Rows] = {p: Rows() for p in read_paths}
    for cid, msgs in raw.items():
        entity = by_id[cid]
        t = np.concatenate(msgs.times) if msgs.times else np.zeros(0, np.int64)
        seqs = np.concatenate(msgs.seqs) if msgs.seqs else np.zeros(0, np.int64)
        values: Any = None
        if entity.kind is Kind.VECTOR:
            values = exact_vectors(entity, msgs.parts)
            if values is None:  # not our hex layout (an older writer): parse the JSON
                values = decode_vectors(entity, msgs.payloads())
        else:
            values = [decode(entity, channels[cid], d) for d in msgs.payloads()]
        rows[entity.path].add(t, (t * FRAME_RATE_HZ) // NS_PER_S, seqs, values)  # ns_to_frame
    return rows


_HEX_PREFIX = np.frombuffer(EXACT_HEX_PREFIX, dtype=np.uint8)
_QUOTE = ord('"')


def exact_vectors(
    entity: Entity, parts: list[tuple[bytes, np.ndarray, np.ndarray, np.ndarray]]
) -> np.ndarray | None:
    """All messages of a VECTOR channel with field names, ``(T, len(fields))`` float64, from
    the hex row every message starts with (one gather and one ``bytes.fromhex`` for the whole
    channel); None when a message does not have that layout."""
    k = len(entity.fields)
    if not k:
        return None
    p, width = len(_HEX_PREFIX), 16 * k
    pieces: list[np.ndarray] = []
    for _, buf, starts, ends in parts:
        if not len(starts):
            continue
        if (ends - starts <= p + width + 1).any():
            return None
        # (n, prefix + hex + closing quote): one row copy per message, no index arrays
        head = sliding_window_view(buf, p + width + 1)[starts]
        if (head[:, :p] != _HEX_PREFIX).any() or (head[:, -1] != _QUOTE).any():
            return None
        pieces.append(head[:, p:-1])
    if not pieces:
        return np.zeros((0, k), dtype=np.float64)
    hexes = np.concatenate(pieces)
    try:
        raw = bytes.fromhex(hexes.tobytes().decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        return None
    if len(raw) != 8 * hexes.size // 16:
        return None
    return np.frombuffer(raw, dtype="<f8").astype(np.float64).reshape(len(hexes), k)


def decode_vectors(entity: Entity, datas: list[bytes]) -> Any:
    """All JSON messages of a VECTOR channel at once: ``(T, len(fields))`` float64, or for a
    VECTOR without field names the rows (one array each; stacked when all the same length)."""
    objs = json.loads(b"[" + b",".join(datas) + b"]")
    if entity.fields:
        fields = entity.fields
        table = [[o[f] for f in fields] for o in objs]
        return np.array(table, dtype=np.float64).reshape(len(objs), -1)  # None -> NaN
    rows = [np.array(o["values"], dtype=np.float64).reshape(-1) for o in objs]
    if len({len(r) for r in rows}) == 1:
        return np.stack(rows)
    return rows


def _episode(
    path: Path,
    by_id: dict[int, Entity],
    channels: dict[int, McapChannel],
    chosen: list[Entity],
    rows: dict[str, Rows],
    truncated: bool,
) -> Episode:
    meta = build_channel(META_RUN, rows.get(META_RUN.path) or Rows())
    if not len(meta):
        raise LogReadError(f"{path}: no meta/run record in this handover log; file is damaged")
    metadata = meta.values[-1]
    info: dict[str, dict[str, str]] = {}
    for cid, e in by_id.items():
        codec = channels[cid].metadata.get(CODEC_KEY)
        if codec:
            info[e.path] = {"codec": codec}
    out: dict[str, Channel] = {
        e.path: build_channel(e, rows.get(e.path) or Rows(), info.get(e.path)) for e in chosen
    }
    return Episode(path, "mcap", dict(metadata), out, truncated)


def _kv(metadata: Any) -> np.ndarray:
    for kv in metadata:
        if kv.key == VALUES_KEY:
            return np.frombuffer(base64.b64decode(kv.value), dtype="<f8").astype(np.float64)
    raise ValueError(f"message without {VALUES_KEY}")


def decode(entity: Entity, channel: McapChannel, data: bytes) -> Any:  # noqa: C901
    """One message of ``entity``'s channel back to the logged value."""
    kind = entity.kind
    if kind is Kind.VECTOR:
        obj = json.loads(data)
        if entity.fields:
            return none_to_nan([obj[f] for f in entity.fields])
        return none_to_nan(obj["values"])
    if kind is Kind.RECORD:
        return json.loads(data)
    if kind in (Kind.TEXT, Kind.EVENT):
        log = Log.FromString(data)
        if kind is Kind.TEXT:
            return log.message
        ev: Event = event_from_text(log.message, _LEVEL.get(log.level, "info"))
        return ev
    if kind is Kind.VIDEO:
        return CompressedVideo.FromString(data).data
    if kind is Kind.IMAGE:
        return CompressedImage.FromString(data).data
    if kind is Kind.CALIBRATION:
        cal = FoxgloveCameraCalibration.FromString(data)
        w = json.loads(channel.metadata[WORLD_FROM_CAMERA_KEY])
        return from_world_from_camera(k=np.array(cal.K, dtype=np.float64).reshape(3, 3),
                                      world_from_camera=np.array(w, dtype=np.float64),
                                      width_px=cal.width, height_px=cal.height)  # fmt: skip
    if kind is Kind.MESH:
        tri = SceneUpdate.FromString(data).entities[0].triangles[0]
        v = np.array([(p.x, p.y, p.z) for p in tri.points], dtype=np.float64).reshape(-1, 3)
        return Mesh(vertices_m=v, triangles=np.array(tri.indices, dtype=np.int64).reshape(-1, 3))
    if kind is Kind.POINTS3D:
        cloud = PointCloud.FromString(data)
        return np.frombuffer(cloud.data, dtype="<f8").reshape(-1, 3).copy()
    if kind is Kind.KEYPOINTS3D:
        return _kv(SceneUpdate.FromString(data).entities[0].metadata).reshape(-1, 3)
    if kind is Kind.BOXES3D:
        return _kv(SceneUpdate.FromString(data).entities[0].metadata).reshape(-1, 10)
    if kind is Kind.POINTS2D:
        return _kv(ImageAnnotations.FromString(data).metadata).reshape(-1, 3)
    if kind is Kind.POSE:
        tf = FrameTransform.FromString(data)
        return _pose(tf)
    if kind is Kind.POSES:
        tfs = FrameTransforms.FromString(data).transforms
        return np.array([_pose_row(tf) for tf in tfs], dtype=np.float64).reshape(-1, 7)
    ann = ImageAnnotations.FromString(data).points[0]
    pts = np.array([(p.x, p.y) for p in ann.points], dtype=np.float64).reshape(-1, 2)
    if kind is Kind.BOX2D:
        return np.array([pts[0, 0], pts[0, 1], pts[2, 0], pts[2, 1]], dtype=np.float64)
    return pts  # POLYGON2D


def _pose(tf: Any) -> np.ndarray:
    return np.array(_pose_row(tf), dtype=np.float64)


def _pose_row(tf: Any) -> tuple[float, ...]:
    """A FrameTransform's translation and rotation quaternion (x, y, z, qx, qy, qz, qw)."""
    t, q = tf.translation, tf.rotation
    return (t.x, t.y, t.z, q.x, q.y, q.z, q.w)
