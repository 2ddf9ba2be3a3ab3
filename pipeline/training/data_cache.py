"""On-disk cache of generated training data (rendered frames and crops).

Rendering training data takes minutes; the training scripts keep each generated
set as ``<folder>/<key>.npz`` so a rerun with the same arguments reuses it.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from replay.dataset import atomic_write_bytes

Arrays = dict[str, NDArray[np.generic]]


def cached_arrays(folder: Path | None, key: str, make: Callable[[], Arrays]) -> Arrays:
    """``make()`` named arrays, kept as ``folder/key.npz`` (written atomically) when
    ``folder`` is given and read back from there on the next call with the same key."""
    if folder is None:
        return make()
    path = Path(folder) / f"{key}.npz"
    if path.exists():
        with np.load(path, allow_pickle=False) as d:
            return {name: d[name] for name in d.files}
    arrays = make()
    buf = io.BytesIO()
    # numpy's stub lets **kwds fill allow_pickle (bool); these are all arrays
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    atomic_write_bytes(path, buf.getvalue())
    return arrays
