"""The indexed side of an ``.mcap``: its summary section and the messages of chosen channels.

A complete file ends with a footer pointing at the summary (channels, chunk
indexes, metadata indexes). :func:`read_summary` parses it with ``struct``
(CRC-checked) instead of ``mcap.reader.SeekingReader``, whose per-field
record parsing costs more than reading the scalars of an episode;
:func:`indexed_messages` then reads and decompresses only the chunks that
hold the wanted channels and locates their messages through the message
indexes, without slicing them (see :class:`Located`).
"""

from __future__ import annotations

import dataclasses
import struct
import zlib
from pathlib import Path
from typing import IO

import lz4.frame
import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, ChunkIndex, Metadata
from numpy.lib.stride_tricks import sliding_window_view

from replay.errors import LogReadError
from replay.log.keys import MCAP_MAGIC

_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc
_RECORD = struct.Struct("<BQ")  # opcode, length
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_CHANNEL, _METADATA, _CHUNK_INDEX, _METADATA_INDEX = 0x04, 0x0C, 0x08, 0x0D
_CHUNK_INDEX_HEAD = struct.Struct("<QQQQ")  # message start/end time, chunk offset, length
_CHUNK_INDEX_TAIL = struct.Struct("<Q")  # message index length (then compression + sizes)
_OFFSET_ENTRY = np.dtype([("channel", "<u2"), ("offset", "<u8")])
_DATA_END = struct.Struct("<BQI")  # opcode 0x0F, length 4, data section CRC
_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, length, start, end, uncompressed size, crc
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, length, channel id, records length
_MESSAGE_HEAD = np.dtype([("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"),
                          ("sequence", "<u4"), ("log_time", "<u8")])  # fmt: skip
"""The first 23 bytes of a Message record (publish time and data follow)."""


@dataclasses.dataclass(frozen=True)
class Summary:
    """What the summary section says: channels by id, chunk indexes, metadata offsets."""

    start: int
    channels: dict[int, Channel]
    chunk_indexes: list[ChunkIndex]
    metadata_offsets: list[tuple[int, int]]  # (offset, length) of each Metadata record


def summary_start(path: Path) -> tuple[int, bytes] | None:
    """(offset, bytes) of the summary section, None without a footer; checks the summary CRC.

    Raises LogReadError on a footer that is not an MCAP footer or a CRC mismatch.
    """
    size = path.stat().st_size
    if size < 2 * len(MCAP_MAGIC) + _FOOTER.size:
        return None
    with path.open("rb") as fh:
        fh.seek(-len(MCAP_MAGIC) - _FOOTER.size, 2)
        tail = fh.read()
        if tail[-len(MCAP_MAGIC) :] != MCAP_MAGIC:
            return None
        opcode, _, start, _, crc = _FOOTER.unpack(tail[: _FOOTER.size])
        footer_at = size - len(MCAP_MAGIC) - _FOOTER.size
        if opcode != 0x02 or not 0 <= start <= footer_at:
            raise LogReadError(f"{path}: corrupt .mcap (bad footer record)")
        body = b""
        if start:
            fh.seek(start)
            body = fh.read(footer_at + _FOOTER.size - 4 - start)
            if crc and zlib.crc32(body) != crc:
                raise LogReadError(f"{path}: corrupt .mcap (summary section CRC mismatch)")
    return int(start), body[: footer_at - start] if start else b""


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise McapError("string overruns its record")
    return buf[pos + 4 : end].decode(), end


def _string_map(buf: bytes, pos: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, pos)
    out: dict[str, str] = {}
    at, end = pos + 4, pos + 4 + n
    while at < end:
        key, at = _string(buf, at)
        out[key], at = _string(buf, at)
    if at != end:
        raise McapError("map overruns its record")
    return out, end


def _channel(body: bytes) -> Channel:
    (cid,), (schema_id,) = _U16.unpack_from(body, 0), _U16.unpack_from(body, 2)
    topic, pos = _string(body, 4)
    encoding, pos = _string(body, pos)
    metadata, _ = _string_map(body, pos)
    return Channel(id=cid, topic=topic, message_encoding=encoding, metadata=metadata,
                   schema_id=schema_id)  # fmt: skip


def _chunk_index(body: bytes) -> ChunkIndex:
    start_t, end_t, offset, length = _CHUNK_INDEX_HEAD.unpack_from(body, 0)
    pos = _CHUNK_INDEX_HEAD.size
    (n,) = _U32.unpack_from(body, pos)
    if n % _OFFSET_ENTRY.itemsize or pos + 4 + n > len(body):
        raise McapError("bad message index offsets in a chunk index")
    entries = np.frombuffer(body, dtype=_OFFSET_ENTRY, count=n // _OFFSET_ENTRY.itemsize,
                            offset=pos + 4)  # fmt: skip
    offsets = dict(zip(entries["channel"].tolist(), entries["offset"].tolist(), strict=True))
    pos += 4 + n
    (index_length,) = _CHUNK_INDEX_TAIL.unpack_from(body, pos)
    compression, pos = _string(body, pos + 8)
    compressed, uncompressed = struct.unpack_from("<QQ", body, pos)
    return ChunkIndex(message_start_time=start_t, message_end_time=end_t,
                      chunk_start_offset=offset, chunk_length=length,
                      message_index_offsets=offsets, message_index_length=index_length,
                      compression=compression, compressed_size=compressed,
                      uncompressed_size=uncompressed)  # fmt: skip


def parse_summary(start: int, section: bytes) -> Summary:
    """Channels, chunk indexes and metadata indexes of a summary section (McapError if bad)."""
    channels: dict[int, Channel] = {}
    chunks: list[ChunkIndex] = []
    metadata: list[tuple[int, int]] = []
    pos = 0
    while pos + _RECORD.size <= len(section):
        opcode, length = _RECORD.unpack_from(section, pos)
        body_at = pos + _RECORD.size
        pos = body_at + length
        if pos > len(section):
            raise McapError("summary record overruns the summary section")
        body = section[body_at:pos]
        if opcode == _CHANNEL:
            channel = _channel(body)
            channels[channel.id] = channel
        elif opcode == _CHUNK_INDEX:
            chunks.append(_chunk_index(body))
        elif opcode == _METADATA_INDEX:
            offset, size = struct.unpack_from("<QQ", body, 0)
            metadata.append((offset, size))
    return Summary(start, channels, chunks, metadata)


def read_metadata(fh: IO[bytes], offset: int, length: int) -> Metadata:
    """The Metadata record at ``offset`` (its whole record is ``length`` bytes)."""
    fh.seek(offset)
    record = fh.read(length)
    if len(record) != length or record[0] != _METADATA:
        raise McapError(f"no metadata record at offset {offset}")
    name, pos = _string(record, _RECORD.size)
    values, _ = _string_map(record, pos)
    return Metadata(name=name, metadata=values)


def check_data_crc(path: Path, summary_at: int) -> None:
    """LogReadError unless the data section's CRC (DataEnd record) matches; reads the whole file."""
    if summary_at < _DATA_END.size:
        return
    with path.open("rb") as fh:
        fh.seek(summary_at - _DATA_END.size)
        opcode, length, crc = _DATA_END.unpack(fh.read(_DATA_END.size))
        if opcode != 0x0F or length != 4:
            raise LogReadError(f"{path}: corrupt .mcap (no DataEnd record before the summary)")
        if not crc:
            return
        fh.seek(0)
        calc, remaining = 0, summary_at - _DATA_END.size
        while remaining:
            block = fh.read(min(remaining, 1 << 24))
            if not block:
                break
            calc = zlib.crc32(block, calc)
            remaining -= len(block)
    if calc != crc:
        raise LogReadError(f"{path}: corrupt .mcap (data section CRC mismatch)")


@dataclasses.dataclass
class Located:
    """The messages of one channel, columnar: per chunk read, the chunk's decompressed bytes
    and where each payload starts and ends in them (nothing sliced until needed)."""

    times: list[np.ndarray] = dataclasses.field(default_factory=list)
    seqs: list[np.ndarray] = dataclasses.field(default_factory=list)
    parts: list[tuple[bytes, np.ndarray, np.ndarray, np.ndarray]] = dataclasses.field(
        default_factory=list
    )

    def add_payloads(self, times: list[int], seqs: list[int], datas: list[bytes]) -> None:
        """Append messages given one by one (the streaming path)."""
        lens = np.fromiter(map(len, datas), dtype=np.int64, count=len(datas))
        ends = np.cumsum(lens)
        joined = b"".join(datas)
        self.times.append(np.array(times, dtype=np.int64))
        self.seqs.append(np.array(seqs, dtype=np.int64))
        self.parts.append((joined, np.frombuffer(joined, np.uint8), ends - lens, ends))

    def payloads(self) -> list[bytes]:
        """Every payload as bytes, in read order."""
        out: list[bytes] = []
        for data, _, starts, ends in self.parts:
            out.extend(data[a:b] for a, b in zip(starts.tolist(), ends.tolist(), strict=True))
        return out


_ZSTD = zstandard.ZstdDecompressor()


def _chunk_data(fh: IO[bytes], ci: ChunkIndex) -> bytes:
    """The decompressed, CRC-checked records of one chunk."""
    fh.seek(ci.chunk_start_offset)
    record = fh.read(ci.chunk_length)
    opcode, _, _, _, size, crc = _CHUNK_HEAD.unpack_from(record)
    if opcode != 0x06:
        raise McapError(f"no chunk at offset {ci.chunk_start_offset}")
    pos = _CHUNK_HEAD.size
    (n,) = _U32.unpack_from(record, pos)
    compression = record[pos + 4 : pos + 4 + n].decode()
    pos += 4 + n
    (length,) = _U64.unpack_from(record, pos)
    data = record[pos + 8 : pos + 8 + length]
    if compression == "zstd":
        data = _ZSTD.decompress(data, max_output_size=size)
    elif compression == "lz4":
        data = lz4.frame.decompress(data)
    elif compression:
        raise McapError(f"unsupported chunk compression {compression!r}")
    if len(data) != size or (crc and zlib.crc32(data) != crc):
        raise McapError(f"chunk at offset {ci.chunk_start_offset}: CRC or size mismatch")
    return data


def indexed_messages(
    fh: IO[bytes], chunk_indexes: list[ChunkIndex], ids: set[int]
) -> dict[int, Located]:
    """Messages of channels ``ids`` via the chunk and message indexes: only the chunks that
    hold them are read and decompressed (CRC-checked), then each channel's records are
    located in the joined chunk data at once (vectorised over messages, not sliced)."""
    datas: list[bytes] = []
    base = 0
    found: dict[int, tuple[list[np.ndarray], list[np.ndarray]]] = {}  # offsets, chunk ends
    for ci in chunk_indexes:
        wanted = sorted(ids & set(ci.message_index_offsets))
        if not wanted:
            continue
        data = _chunk_data(fh, ci)
        datas.append(data)
        index_start = min(ci.message_index_offsets.values())
        fh.seek(index_start)
        index_block = fh.read(ci.message_index_length)
        for cid in wanted:
            at = ci.message_index_offsets[cid] - index_start
            op, _, channel, rec_len = _INDEX_HEAD.unpack_from(index_block, at)
            if op != 0x07 or channel != cid:
                raise McapError(f"bad message index for channel {cid}")
            entries = np.frombuffer(index_block, dtype="<u8", count=rec_len // 8,
                                    offset=at + _INDEX_HEAD.size)  # fmt: skip
            offs, ends = found.setdefault(cid, ([], []))
            offs.append(entries[1::2].astype(np.int64) + base)
            ends.append(np.full(len(offs[-1]), base + len(data), dtype=np.int64))
        base += len(data)
    if not datas:
        return {}
    joined = datas[0] if len(datas) == 1 else b"".join(datas)
    buf = np.frombuffer(joined, dtype=np.uint8)
    raw: dict[int, Located] = {}
    for cid, (offs_parts, end_parts) in found.items():
        offs, chunk_ends = np.concatenate(offs_parts), np.concatenate(end_parts)
        if not len(offs):
            continue
        if (offs + 31 > chunk_ends).any():
            raise McapError(f"message index of channel {cid} points outside its chunk")
        # the record heads, one row each: opcode, length, channel, sequence, log time
        head = np.ascontiguousarray(sliding_window_view(buf, 23)[offs]).view(_MESSAGE_HEAD)[:, 0]
        if (head["opcode"] != 0x05).any() or (head["channel"] != cid).any():
            raise McapError(f"message index of channel {cid} points at another record")
        starts, ends = offs + 31, offs + 9 + head["length"].astype(np.int64)
        if (ends > chunk_ends).any() or (ends < starts).any():
            raise McapError(f"message of channel {cid} overruns its chunk")
        raw[cid] = Located([head["log_time"].astype(np.int64)],
                           [head["sequence"].astype(np.int64)],
                           [(joined, buf, starts, ends)])  # fmt: skip
    return raw
