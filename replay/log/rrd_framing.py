"""The one place that knows the byte layout of an ``.rrd`` (rerun-sdk 0.41.0): a killed
writer's complete prefix.

Rerun has no public API that reads a truncated ``.rrd``: ``RrdReader`` refuses a
file whose last message is cut off ("Message payload ... exceeds file size"),
and ``RrdReader.store()`` one without the footer. Complete files are read with
the public API alone (:mod:`replay.log.read_rrd`); only when that fails is the
file's framing walked here, to tell a killed writer's file (its complete
messages are copied to a temporary file and streamed) from a corrupt one. So
the cost of the public path is nil for complete files, and there is no public
path at all for a truncated one.

The layout, checked for ``rerun-sdk`` :data:`VERIFIED_FOR`: a 12-byte file
header starting with :data:`~replay.log.keys.RRD_MAGIC`, then messages of a
16-byte header (kind ``<u8``, payload length ``<u8``) and the payload; kind 0
ends the stream; a complete file then has a 32-byte trailer ending in
``RRF2FOOT`` + version. ``tests/replay/test_rrd_framing.py`` fails (a named
error, not wrong data) when the installed rerun-sdk is another version or
writes another layout; when it does, re-check the layout above and update
:data:`VERIFIED_FOR`.
"""

from __future__ import annotations

import struct
from importlib.metadata import version
from pathlib import Path

from replay.errors import LogReadError
from replay.log.keys import RRD_MAGIC

VERIFIED_FOR = "0.41.0"
"""The rerun-sdk version whose layout this module was checked against."""
HEADER_BYTES = 12
TRAILER_BYTES = 32
TRAILER_MAGIC = b"RRF2FOOT"
KIND_END = 0
KNOWN_KINDS = frozenset({0, 1, 2, 3})
_MESSAGE_HEAD = struct.Struct("<QQ")  # kind, payload length


def installed_rerun() -> str:
    """The installed rerun-sdk version."""
    return version("rerun-sdk")


def _corrupt(path: Path, what: str) -> LogReadError:
    found = installed_rerun()
    note = "" if found == VERIFIED_FOR else (
        f"; rerun-sdk {found} is installed but replay.log.rrd_framing knows the layout of "
        f"{VERIFIED_FOR}: pin rerun-sdk=={VERIFIED_FOR} or update that module")
    return LogReadError(f"{path}: corrupt .rrd ({what}){note}")


def complete_prefix(path: Path) -> tuple[int, bool]:
    """(bytes of complete messages, whether the end message and the trailer are there).

    Raises LogReadError when the bytes are not an RRD's framing (corrupt file).
    """
    size = path.stat().st_size
    if size < HEADER_BYTES:
        raise LogReadError(f"{path}: {size} bytes, too short for an .rrd header; file is truncated")
    with path.open("rb") as fh:
        if not fh.read(HEADER_BYTES).startswith(RRD_MAGIC):
            raise _corrupt(path, "no RRD file header")
        off = HEADER_BYTES
        while off + _MESSAGE_HEAD.size <= size:
            fh.seek(off)
            kind, length = _MESSAGE_HEAD.unpack(fh.read(_MESSAGE_HEAD.size))
            if kind not in KNOWN_KINDS:
                raise _corrupt(path, f"bad message header at byte {off}")
            if off + _MESSAGE_HEAD.size + length > size:
                break
            off += _MESSAGE_HEAD.size + length
            if kind == KIND_END:
                if off + TRAILER_BYTES > size:
                    return off, False
                fh.seek(off)
                trailer = fh.read(TRAILER_BYTES)
                return off, trailer[20:28] == TRAILER_MAGIC
    return off, False
