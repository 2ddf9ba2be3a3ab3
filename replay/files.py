"""Writing results: output folders checked up front, atomic writes with the usual file mode,
and output names that do not collide.

>>> unique_stems(["a/run.mcap", "b/run.mcap", "c/other.rrd"])
['a-run', 'b-run', 'other']
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from replay.errors import InputError


def default_file_mode() -> int:
    """The mode a plain ``open(path, "w")`` gives a new file: 0o666 minus the umask."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temp file in the same folder and a rename; the
    file gets the usual mode (umask), not the temp file's 0600."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, default_file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def output_dir(path: str | os.PathLike[str], flag: str = "--out") -> Path:
    """Create (if needed) and return the output folder ``path``; :class:`InputError` (one
    line, exit 2) when it is a file, cannot be created or is not writable."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"{flag} {out}: is a file, not a folder; give a folder to write into")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{flag} {out}: cannot create the folder ({exc.strerror or exc}); "
                         "give a writable folder") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {out}: the folder is not writable; give a writable folder")
    return out


def output_file(path: str | os.PathLike[str], flag: str = "--out",
                example: str = "out.npz") -> Path:
    """Check, before any work, that ``path`` can be written as a file and return it: not a
    folder (nor written as one, ending in ``/``), its folder created if missing and writable
    (:func:`output_dir`, which also names a file in the way); :class:`InputError` (one line,
    exit 2) otherwise. ``example``: the file name the message suggests inside a folder."""
    text = os.fspath(path)
    out = Path(text)
    if text.endswith(("/", os.sep)) or out.is_dir():
        raise InputError(f"{flag} {text}: names a folder; give the file to write, e.g. "
                         f"{out / example}")  # fmt: skip
    missing = missing_folders(out.parent)
    first = missing[-1].parent if missing else out.parent
    if first.exists() and not first.is_dir():
        raise InputError(f"{flag} {text}: {first} is a file, not a folder; give a path in a "
                         "folder")  # fmt: skip
    output_dir(out.parent, f"{flag} {text}: folder")
    return out


def missing_folders(path: str | os.PathLike[str]) -> list[Path]:
    """The folders of ``path`` (itself included) that do not exist yet, innermost first:
    what writing there would create (:func:`remove_if_empty` takes them back)."""
    p = Path(path)
    return [q for q in (p, *p.parents) if not q.exists()]


def remove_if_empty(folders: Sequence[Path]) -> None:
    """Remove each of ``folders`` (innermost first) that exists and is empty, stopping at the
    first that is not: a refused command leaves no empty folder it made behind, and
    nothing it wrote is touched (only empty folders are removed)."""
    for q in folders:
        try:
            q.rmdir()
        except FileNotFoundError:
            continue
        except OSError:  # not empty, not a folder, or not ours to remove: stop there
            return


def unique_stems(paths: Sequence[str | os.PathLike[str]]) -> list[str]:
    """One output name per input: its stem, prefixed by parent folder names where two inputs
    share a stem (``a/run.mcap``, ``b/run.mcap`` → ``a-run``, ``b-run``), numbered as a last
    resort — so derived logs of same-named runs never overwrite each other."""
    ps = [Path(p).resolve() for p in paths]
    stems = [p.stem for p in ps]
    for depth in range(1, 8):
        groups: dict[str, set[Path]] = {}
        for s, p in zip(stems, ps, strict=True):
            groups.setdefault(s, set()).add(p)
        clash = {s for s, members in groups.items() if len(members) > 1}  # different files
        if not clash:
            break
        for i, p in enumerate(ps):
            if stems[i] in clash:
                parents = [q.name for q in p.parents][:depth][::-1]
                stems[i] = "-".join([*[x for x in parents if x], p.stem])
    seen: dict[str, int] = {}
    out = []
    for s in stems:
        seen[s] = seen.get(s, 0) + 1
        out.append(s if seen[s] == 1 else f"{s}-{seen[s]}")
    return out
