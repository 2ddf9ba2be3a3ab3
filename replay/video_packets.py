"""Encoded video access units read from a container file, ready to log.

:func:`iter_packets` demuxes an ``.mp4`` (PyAV, imported when called) into the
samples a ``VideoStream`` needs: AV1 keyframes carry their sequence header,
H.264 is Annex B with in-band parameter sets. Shared by perception (logging a
recording's camera streams) and the synthetic-recording generator (its
ground-truth logs), so neither imports the other.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from replay.schema import FRAME_RATE_HZ


def iter_packets(path: Path) -> Iterator[tuple[int, bytes, bool]]:
    """Encoded access units of a video in decode order: (frame index, bytes, keyframe).

    H.264 is converted to Annex B (parameter sets in-band) for the viewers;
    AV1 keyframes get the sequence header from the container prepended when
    the sample lacks it. Frame index = presentation order.
    """
    import av

    with av.open(str(path)) as box:
        stream = box.streams.video[0]
        name = stream.codec_context.name
        bsf = None
        if name == "h264":
            from av.bitstream import BitStreamFilterContext

            bsf = BitStreamFilterContext("h264_mp4toannexb", stream)
        seq_header = b""
        extradata = stream.codec_context.extradata or b""
        if name in ("av1", "libdav1d", "libaom-av1") and len(extradata) > 4:
            seq_header = bytes(extradata[4:])  # av1C: 4-byte header, then config OBUs
        tb = stream.time_base
        rate = stream.average_rate or FRAME_RATE_HZ  # a stream without a rate: ours
        start = stream.start_time or 0
        packets = list(box.demux(stream))
        out: list[Any] = []
        for p in packets:
            if bsf is None:
                out.append(p)
            else:
                out.extend(bsf.filter(p))
        if bsf is not None:
            out.extend(bsf.filter(None))
        for p in out:
            if not p.size:
                continue
            data = bytes(p)
            key = bool(p.is_keyframe)
            if seq_header and key and not _has_av1_sequence_header(data):
                data = seq_header + data
            pts = p.pts if p.pts is not None else p.dts
            frame = int(round(float((pts - start) * tb * rate))) if pts is not None else 0
            yield frame, data, key


def _has_av1_sequence_header(data: bytes) -> bool:
    """Whether the first OBUs of an AV1 sample include a sequence header (type 1)."""
    i = 0
    while i < len(data):
        header = data[i]
        obu_type = (header >> 3) & 0xF
        if obu_type == 1:
            return True
        has_ext = (header >> 2) & 1
        has_size = (header >> 1) & 1
        j = i + 1 + has_ext
        if not has_size:
            return False
        size, shift = 0, 0
        while j < len(data):
            byte = data[j]
            size |= (byte & 0x7F) << shift
            j += 1
            shift += 7
            if not byte & 0x80:
                break
        if obu_type not in (2, 1):  # past the temporal delimiter: no header
            return False
        i = j + size
    return False
