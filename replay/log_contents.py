"""What a run log holds, read back from ``.rrd`` or ``.mcap``: an :class:`Episode`
(its metadata and one :class:`Channel` per entity).

(Not to be confused with :mod:`sim.episode`, which *runs* a simulated episode.)

The readers (:func:`replay.log.read_episode`) build it; this module imports
nothing of :mod:`replay.log`, so every layer may use the model.

>>> ep = read_episode("out/run.mcap")                      # doctest: +SKIP
>>> ep.channels["robot/joints"].values.shape               # doctest: +SKIP
(2400, 6)

Per entity a :class:`Channel` holds ``frames`` (int64, the ``frame``
timeline), ``times_ns`` (int64, ``sim_time``) and ``values``:

* array kinds with a fixed shape (VECTOR, BOX2D, POSE, keypoints, and any
  entity with ``rows`` set): ``np.ndarray`` of shape ``(T, *shape)``, float64;
* variable-size arrays (POINTS3D without ``rows``, POLYGON2D, POSES):
  ``list[np.ndarray]`` (:meth:`Channel.stacked` stacks equal shapes);
* TEXT ``list[str]``, EVENT ``list[Event]``, RECORD ``list[dict]``, MESH
  ``list[Mesh]``, CALIBRATION ``list[CameraCalibration]``, VIDEO/IMAGE ``list[bytes]``.

Static entities have one row at frame 0 / time 0. Rows are ordered by sim
time, ties in logging order. A VIDEO channel's ``info["codec"]`` is its codec.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay.errors import InputError
from replay.schema import Entity, Kind


@dataclasses.dataclass(frozen=True)
class Channel:
    """The rows of one entity: frame index, sim time (ns) and values (see module doc)."""

    entity: Entity
    frames: NDArray[np.int64]
    times_ns: NDArray[np.int64]
    values: Any
    info: Mapping[str, str] = dataclasses.field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def path(self) -> str:
        """The entity path."""
        return self.entity.path

    @property
    def kind(self) -> Kind:
        """The entity kind."""
        return self.entity.kind

    def stacked(self) -> NDArray[np.float64]:
        """Values as one ``(T, ...)`` float64 array (variable-size rows must agree)."""
        if isinstance(self.values, np.ndarray):
            return self.values
        try:
            return np.stack([np.asarray(v, dtype=np.float64) for v in self.values])
        except ValueError as exc:
            raise InputError(f"{self.path}: rows of different shapes ({exc})") from None

    def last(self) -> Any:
        """The last row's value (IndexError when empty)."""
        return self.values[-1]


@dataclasses.dataclass(frozen=True)
class Episode:
    """One run read back: metadata (``meta/run``) and a channel per entity path."""

    path: Path
    format: str  # "rrd" | "mcap"
    metadata: dict[str, Any]
    channels: dict[str, Channel]
    truncated: bool = False

    def __contains__(self, path: object) -> bool:
        return path in self.channels

    def get(self, path: str) -> Channel | None:
        """The channel of ``path`` or None."""
        return self.channels.get(path)

    def require(self, path: str | Entity, purpose: str = "") -> Channel:
        """The channel of ``path``; InputError naming the file and the entity when absent."""
        key = path.path if isinstance(path, Entity) else path
        ch = self.channels.get(key)
        if ch is None or len(ch) == 0:
            why = f" (needed for {purpose})" if purpose else ""
            raise InputError(
                f"{self.path}: entity {key} is missing{why}; "
                "was it logged, or excluded by entities=?"
            )
        return ch
