"""Fast paths of the MCAP sink: protobuf wire encoding of the hot messages, quick appends.

The per-step messages (FrameTransforms of 15 links at 240 Hz, keypoint
scenes, 2D keypoints) are written straight in protobuf wire format with
``struct``/numpy instead of building thousands of message objects; the
bytes decode with the stock Foxglove classes (the tests and
``tests.logcheck.check_mcap`` decode every message with them).

:class:`FastWriter` is the one place that uses private internals of a
library: ``mcap.writer.Writer``'s name-mangled statistics, chunk builder,
chunk size, compression and chunk finaliser (mcap :data:`VERIFIED_FOR`,
pinned in pyproject.toml). It appends a message to the current chunk
without the per-message ``Message`` record object and index bookkeeping of
the public ``add_message``, and picks the compression per chunk (lz4 for
light and bulk chunks, none for already-encoded media), which the public API
cannot (one compression per writer). Why not the public API: measured with
``benchmarks/bench_log_internals.py`` (7 alternating pairs in one process,
load average 14-23 on 2 cores, 2026-12-17), writing the issue-#2 episode's
``.mcap`` through ``add_message`` + ``flush`` costs 1.135x the wall time
(median of per-pair ratios, 0.425 s against 0.366 s) and 1.215x the CPU:
more than the 10 % the logging benchmark may lose. The files read back the
same either way.

So that a different mcap cannot write wrong files silently, importing this
module checks the installed version and the attributes used
(:func:`check_mcap_internals`) and raises :class:`RuntimeError` naming what
changed; ``tests/replay/test_mcap_wire.py`` also checks that the bytes
:class:`FastWriter` writes equal those of the public writer.
"""

from __future__ import annotations

import io
import struct
from importlib.metadata import version
from typing import Any

import numpy as np
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer

VERIFIED_FOR = "1.6.0"
"""The mcap version whose ``Writer`` internals :class:`FastWriter` was checked against."""
_WRITER_ATTRIBUTES = ("_Writer__statistics", "_Writer__chunk_builder", "_Writer__chunk_size",
                      "_Writer__compression")  # fmt: skip
_STATISTICS_FIELDS = ("message_count", "message_start_time", "message_end_time",
                      "channel_message_counts")  # fmt: skip
_CHUNK_FIELDS = ("num_messages", "message_start_time", "message_end_time", "message_indices",
                 "record_writer")  # fmt: skip
_RECORD_WRITER_METHODS = ("start_record", "write2", "write4", "write", "finish_record")


def check_mcap_internals(installed: str | None = None) -> None:
    """RuntimeError unless the installed mcap (or ``installed``) is :data:`VERIFIED_FOR` and
    a ``Writer`` has the private attributes :class:`FastWriter` uses."""
    found = installed if installed is not None else version("mcap")
    fix = (f"install mcap=={VERIFIED_FOR} (pinned in pyproject.toml), or re-check "
           "replay/log/mcap_wire.py's FastWriter against it (tests/replay/test_mcap_wire.py) "
           "and update VERIFIED_FOR")  # fmt: skip
    if found != VERIFIED_FOR:
        raise RuntimeError(f"mcap {found} is installed but replay.log.mcap_wire uses private "
                           f"internals of mcap {VERIFIED_FOR}; {fix}")  # fmt: skip
    writer = Writer(io.BytesIO(), chunk_size=1024, compression=CompressionType.NONE)
    missing = [a for a in _WRITER_ATTRIBUTES if not hasattr(writer, a)]
    missing += [a for a in ("_Writer__finalize_chunk",) if not callable(getattr(writer, a, None))]
    if not missing:
        stats = getattr(writer, "_Writer__statistics")  # noqa: B009 - a mangled name
        chunk = getattr(writer, "_Writer__chunk_builder")  # noqa: B009
        missing += [f"Statistics.{f}" for f in _STATISTICS_FIELDS if not hasattr(stats, f)]
        missing += [f"ChunkBuilder.{f}" for f in _CHUNK_FIELDS if not hasattr(chunk, f)]
        record_writer = getattr(chunk, "record_writer", None)
        missing += [f"RecordBuilder.{m}" for m in (*_RECORD_WRITER_METHODS, "_buffer")
                    if not hasattr(record_writer, m)]  # fmt: skip
    if missing:
        raise RuntimeError(f"mcap {found}: Writer lacks {', '.join(missing)}, which "
                           f"replay.log.mcap_wire.FastWriter uses; {fix}")  # fmt: skip


check_mcap_internals()

_MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_MESSAGE_OPCODE = 0x05
_VEC3_TAG = b"\x22\x1b"  # FrameTransform.translation (4), 27 bytes
_QUAT_TAG = b"\x2a\x24"  # FrameTransform.rotation (5), 36 bytes


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        low = n & 0x7F
        n >>= 7
        if n:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


_SMALL_VARINTS = [_varint(n) for n in range(1 << 14)]


def varint(n: int) -> bytes:
    """Protobuf base-128 varint of a non-negative int."""
    return _SMALL_VARINTS[n] if n < 16384 else _varint(n)


def field(number: int, payload: bytes) -> bytes:
    """A length-delimited field (sub-message, string or bytes)."""
    return varint(number << 3 | 2) + varint(len(payload)) + payload


def timestamp(t_ns: int) -> bytes:
    """A ``google.protobuf.Timestamp`` payload."""
    secs, nanos = divmod(t_ns, 1_000_000_000)
    out = b""
    if secs:
        out += b"\x08" + varint(secs)
    if nanos:
        out += b"\x10" + varint(nanos)
    return out


_TAIL_FIELDS = [("vt", "S2"), ("tx", "u1"), ("x", "<f8"), ("ty", "u1"), ("y", "<f8"),
                ("tz", "u1"), ("z", "<f8"), ("qt", "S2"), ("tqx", "u1"), ("qx", "<f8"),
                ("tqy", "u1"), ("qy", "<f8"), ("tqz", "u1"), ("qz", "<f8"), ("tqw", "u1"),
                ("qw", "<f8")]  # fmt: skip
_TAIL_BYTES = 2 + 27 + 2 + 36


def frame_transforms(t_ns: int, parent: str, children: list[bytes], poses: np.ndarray) -> bytes:
    """A ``foxglove.FrameTransforms`` message (one transform per pose row x, y, z, qx, qy, qz,
    qw); ``children`` are the child frame ids, all of the same length (vectorised)."""
    n = len(children)
    if n == 0:
        return b""
    head = field(1, timestamp(t_ns)) + field(2, parent.encode())
    child_len = len(children[0])
    body_len = len(head) + 1 + len(varint(child_len)) + child_len + _TAIL_BYTES
    pre = b"\x0a" + varint(body_len) + head + b"\x1a" + varint(child_len)
    dtype = np.dtype([("pre", f"S{len(pre)}"), ("child", f"S{child_len}"), *_TAIL_FIELDS])
    rec = np.empty(n, dtype=dtype)
    rec["pre"] = pre
    rec["child"] = children
    rec["vt"], rec["qt"] = _VEC3_TAG, _QUAT_TAG
    for tag, name, col in ((0x09, "x", 0), (0x11, "y", 1), (0x19, "z", 2), (0x09, "qx", 3),
                           (0x11, "qy", 4), (0x19, "qz", 5), (0x21, "qw", 6)):  # fmt: skip
        rec["t" + name] = tag
        rec[name] = poses[:, col]
    return rec.tobytes()


_POINT3 = np.dtype([("tag", "u1"), ("len", "u1"), ("tx", "u1"), ("x", "<f8"), ("ty", "u1"),
                    ("y", "<f8"), ("tz", "u1"), ("z", "<f8")])  # fmt: skip
_POINT2 = np.dtype([("tag", "u1"), ("len", "u1"), ("tx", "u1"), ("x", "<f8"), ("ty", "u1"),
                    ("y", "<f8")])  # fmt: skip


def repeated_point3(number: int, points: np.ndarray) -> bytes:
    """Field ``number`` repeated as ``foxglove.Point3`` for each row of ``points`` (N, 3)."""
    rec = np.empty(len(points), dtype=_POINT3)
    rec["tag"], rec["len"] = number << 3 | 2, 27
    rec["tx"], rec["ty"], rec["tz"] = 0x09, 0x11, 0x19
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    return rec.tobytes()


def repeated_point2(number: int, points: np.ndarray) -> bytes:
    """Field ``number`` repeated as ``foxglove.Point2`` for each row of ``points`` (N, 2)."""
    rec = np.empty(len(points), dtype=_POINT2)
    rec["tag"], rec["len"] = number << 3 | 2, 18
    rec["tx"], rec["ty"] = 0x09, 0x11
    rec["x"], rec["y"] = points[:, 0], points[:, 1]
    return rec.tobytes()


_CUBE_BYTES = 2 + (2 + 27) + (2 + 36) + (2 + 27) + (2 + 36)
"""A CubePrimitive's length: pose { position, orientation }, size, color."""
_CUBE = struct.Struct("<3s4s" + "Bd" * 3 + "2s" + "Bd" * 4 + "2s" + "Bd" * 3 + "38s")


def repeated_cubes(number: int, boxes: np.ndarray, color: bytes) -> bytes:
    """Field ``number`` repeated as ``foxglove.CubePrimitive`` for each row of ``boxes``
    (N, 10): centre x, y, z, half sizes (the cube's size is twice), quaternion xyzw; every
    cube in ``color`` (a ``foxglove.Color`` payload of four doubles, 36 bytes)."""
    assert len(color) == 36, "a Color payload is four doubles"
    head = varint(number << 3 | 2) + varint(_CUBE_BYTES)
    assert len(head) == 3, "a field number below 16"
    pose = b"\x0a" + varint(2 + 27 + 2 + 36) + b"\x0a\x1b"  # pose { position {
    tail = b"\x1a\x24" + color
    pack = _CUBE.pack
    return b"".join(
        pack(head, pose, 0x09, x, 0x11, y, 0x19, z, b"\x12\x24", 0x09, qx, 0x11, qy, 0x19, qz,
             0x21, qw, b"\x12\x1b", 0x09, 2 * hx, 0x11, 2 * hy, 0x19, 2 * hz, tail)
        for x, y, z, hx, hy, hz, qx, qy, qz, qw in boxes.tolist()
    )  # fmt: skip


def packed_fixed32(number: int, values: np.ndarray) -> bytes:
    """A packed repeated fixed32 field."""
    return field(number, np.asarray(values, dtype="<u4").tobytes()) if len(values) else b""


def double(number: int, value: float) -> bytes:
    """A double field (always written, even 0)."""
    return varint(number << 3 | 1) + struct.pack("<d", value)


def enum(number: int, value: int) -> bytes:
    """A varint/enum field (omitted when 0, as proto3 does)."""
    return varint(number << 3) + varint(value) if value else b""


IDENTITY_POSE = field(2, b"\x21" + struct.pack("<d", 1.0))  # Pose.orientation = (0, 0, 0, 1)


class _FastMessageIndex(MessageIndex):
    """A MessageIndex that writes its (time, offset) pairs in one block."""

    def write(self, stream: Any) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 16)
        stream.write(np.asarray(self.records, dtype="<u8").tobytes())
        stream.finish_record()


class FastWriter(Writer):
    """``mcap.writer.Writer`` with :meth:`add_message_fast` (same records, fewer objects)."""

    def add_message_fast(self, channel_id: int, t_ns: int, data: bytes, sequence: int) -> None:
        """Add a message with log_time = publish_time = ``t_ns`` to the current chunk."""
        stats: Any = self._Writer__statistics  # type: ignore[attr-defined]
        if stats.message_count == 0 or t_ns < stats.message_start_time:
            stats.message_start_time = t_ns
        if t_ns > stats.message_end_time:
            stats.message_end_time = t_ns
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        chunk: Any = self._Writer__chunk_builder  # type: ignore[attr-defined]
        if chunk.num_messages == 0 or t_ns < chunk.message_start_time:
            chunk.message_start_time = t_ns
        if t_ns > chunk.message_end_time:
            chunk.message_end_time = t_ns
        buf = chunk.record_writer._buffer
        index = chunk.message_indices.get(channel_id)
        if index is None:
            index = chunk.message_indices[channel_id] = _FastMessageIndex(channel_id, [])
        index.records.append((t_ns, buf.tell()))
        buf.write(_MESSAGE_HEADER.pack(_MESSAGE_OPCODE, 22 + len(data), channel_id, sequence,
                                       t_ns, t_ns))  # fmt: skip
        buf.write(data)
        chunk.num_messages += 1
        if buf.tell() > self._Writer__chunk_size:  # type: ignore[attr-defined]
            self._Writer__finalize_chunk()  # type: ignore[attr-defined]

    def end_chunk(self, compression: CompressionType) -> None:
        """Finish the chunk in progress with ``compression`` and push everything to the file."""
        chosen = self._Writer__compression  # type: ignore[has-type]
        self._Writer__compression = compression
        try:
            self.flush()  # type: ignore[no-untyped-call]
        finally:
            self._Writer__compression = chosen
