"""Read a run log, ``.rrd`` or ``.mcap``, into an :class:`~replay.log_contents.Episode`.

The format is told by the file's first bytes (:mod:`replay.log.keys`). Each
reader is imported when a file of its format is read (so reading MCAP never
imports the Rerun SDK); neither reader imports this module.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from replay.errors import LogReadError
from replay.log.keys import MCAP_MAGIC, RRD_MAGIC
from replay.log_contents import Episode
from replay.schema import Entity


def check_file(path: Path) -> bytes:
    """The first bytes of a log file; LogReadError when missing, empty or not a file."""
    if not path.exists():
        raise LogReadError(f"{path}: no such file")
    if not path.is_file():
        raise LogReadError(f"{path}: not a file")
    with path.open("rb") as fh:
        head = fh.read(16)
    if not head:
        raise LogReadError(f"{path}: empty file (0 bytes); the writer probably died at start")
    return head


def read_episode(
    path: str | Path,
    entities: Iterable[str | Entity] | None = None,
    include_heavy: bool = False,
    allow_truncated: bool = False,
    exclude: Iterable[str | Entity] = (),
) -> Episode:
    """Read a ``.rrd`` or ``.mcap`` run log into an :class:`Episode`.

    ``entities`` limits the paths read (heavy VIDEO/IMAGE entities are read
    only when named here or with ``include_heavy``); ``exclude`` names paths not to read
    (for a reader that needs all but a few). A truncated file (writer
    killed) raises :class:`LogReadError` unless ``allow_truncated``, which
    reads its complete prefix. Every problem is one :class:`LogReadError` line
    naming the file.
    """
    p = Path(path)
    head = check_file(p)
    wanted = None if entities is None else {e.path if isinstance(e, Entity) else e.lstrip("/")
                                            for e in entities}  # fmt: skip
    skip = frozenset(e.path if isinstance(e, Entity) else e.lstrip("/") for e in exclude)
    if head.startswith(MCAP_MAGIC):
        from replay.log.read_mcap import read_mcap

        return read_mcap(p, wanted, include_heavy, allow_truncated, skip)
    if head.startswith(RRD_MAGIC):
        from replay.log.read_rrd import read_rrd

        return read_rrd(p, wanted, include_heavy, allow_truncated, skip)
    raise LogReadError(
        f"{p}: not a Rerun .rrd or MCAP file (starts with {head[:8]!r}); "
        "pass a log written by handover"
    )
