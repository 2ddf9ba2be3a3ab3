"""The estimates record: what perception hands the simulator (DESIGN §2).

Per frame of the recording: container centroid (raw and filtered) and
orientation, both hands' 3D keypoints, the tracked boxes; once per recording:
the LoDE shape and dimensions, filling decision and mass. All positions are in
the world frame (calibration board, z up, metres) unless named otherwise.
Missing values are NaN (an undetected hand, a lost container).

Saved as one ``.npz`` (arrays) whose ``meta`` entry is a JSON string, written
atomically. Importers (challenge CSV, oracle) produce the same record.

>>> est = Estimates.empty("C1/s0_fi3_fu2_b0_l0", n_frames=3)
>>> est.n_frames, est.hands_m.shape
(3, (3, 2, 21, 3))
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay.errors import InputError
from replay.files import default_file_mode
from replay.schema import FILLING_CLASSES, FRAME_RATE_HZ, N_HAND_KEYPOINTS

WHAT_ESTIMATES_ARE = ("give the estimates.npz that `handover perceive`/`run` writes (or "
                      "`import-estimates` makes from a challenge CSV), or `oracle`")

FloatArray = NDArray[np.float64]

_ARRAYS = (
    "centroid_m", "centroid_raw_m", "orientation_xyzw", "hands_m", "hands_raw_m",
    "boxes_px", "filling_probs", "shape_points_m", "width_profile_m",
)  # fmt: skip
_SCALARS = (
    "width_top_m", "width_bottom_m", "width_max_m", "height_m", "volume_ml",
    "container_mass_kg", "filling_mass_kg", "mass_kg",
)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Estimates:
    """Per-frame and per-recording estimates of one recording.

    Shapes (T frames): ``centroid_m``/``centroid_raw_m`` (T, 3);
    ``orientation_xyzw`` (T, 4) container orientation quaternion (from the
    hand frame); ``hands_m``/``hands_raw_m`` (T, 2, 21, 3), hand order
    (left, right); ``boxes_px`` (T, 2, 4) per view x0, y0, x1, y1;
    ``filling_probs`` (T, 8) fused, order ``schema.FILLING_CLASSES``;
    ``shape_points_m`` (N, 3) LoDE cloud in the container frame
    (centroid-relative, z up); ``width_profile_m`` (H, 2) rows of
    (z_m, radius_m) in the container frame.
    """

    recording_id: str
    source: str  # "vision", "oracle", "csv:<team>", ...
    centroid_m: FloatArray
    centroid_raw_m: FloatArray
    orientation_xyzw: FloatArray
    hands_m: FloatArray
    hands_raw_m: FloatArray
    boxes_px: FloatArray
    filling_probs: FloatArray
    shape_points_m: FloatArray
    width_profile_m: FloatArray
    width_top_m: float
    width_bottom_m: float
    width_max_m: float
    height_m: float
    volume_ml: float
    filling_class: str
    container_mass_kg: float
    filling_mass_kg: float
    mass_kg: float
    frame_rate_hz: float = float(FRAME_RATE_HZ)
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        t = self.centroid_m.shape[0]
        expected = {
            "centroid_m": (t, 3),
            "centroid_raw_m": (t, 3),
            "orientation_xyzw": (t, 4),
            "hands_m": (t, 2, N_HAND_KEYPOINTS, 3),
            "hands_raw_m": (t, 2, N_HAND_KEYPOINTS, 3),
            "boxes_px": (t, 2, 4),
            "filling_probs": (t, len(FILLING_CLASSES)),
        }
        for name, shape in expected.items():
            got = getattr(self, name).shape
            if got != shape:
                raise ValueError(f"Estimates.{name}: shape {got}, expected {shape}")
        if self.shape_points_m.ndim != 2 or self.shape_points_m.shape[1:] != (3,):
            raise ValueError(f"Estimates.shape_points_m: shape {self.shape_points_m.shape}")
        if self.filling_class not in FILLING_CLASSES:
            raise ValueError(f"Estimates.filling_class: {self.filling_class!r} not a class")

    @property
    def n_frames(self) -> int:
        """Number of video frames T."""
        return int(self.centroid_m.shape[0])

    @classmethod
    def empty(cls, recording_id: str, n_frames: int, source: str = "none") -> Estimates:
        """All-NaN estimates of ``n_frames`` frames (a start for importers and tests)."""
        nan = np.full
        return cls(
            recording_id=recording_id,
            source=source,
            centroid_m=nan((n_frames, 3), np.nan),
            centroid_raw_m=nan((n_frames, 3), np.nan),
            orientation_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (n_frames, 1)),
            hands_m=nan((n_frames, 2, N_HAND_KEYPOINTS, 3), np.nan),
            hands_raw_m=nan((n_frames, 2, N_HAND_KEYPOINTS, 3), np.nan),
            boxes_px=nan((n_frames, 2, 4), np.nan),
            filling_probs=nan((n_frames, len(FILLING_CLASSES)), 1.0 / len(FILLING_CLASSES)),
            shape_points_m=np.zeros((0, 3)),
            width_profile_m=np.zeros((0, 2)),
            width_top_m=np.nan,
            width_bottom_m=np.nan,
            width_max_m=np.nan,
            height_m=np.nan,
            volume_ml=np.nan,
            filling_class="unknown",
            container_mass_kg=np.nan,
            filling_mass_kg=np.nan,
            mass_kg=np.nan,
        )

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write to ``path`` (``.npz``) atomically: temp file in the same folder, then rename."""
        path = Path(path)
        meta = {
            "format": "handover.estimates/1",
            "recording_id": self.recording_id,
            "source": self.source,
            "filling_class": self.filling_class,
            "frame_rate_hz": self.frame_rate_hz,
            "extra": self.extra,
            **{name: float(getattr(self, name)) for name in _SCALARS},
        }
        arrays: dict[str, Any] = {
            name: np.asarray(getattr(self, name), dtype=np.float64) for name in _ARRAYS
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez_compressed(f, meta=np.array(json.dumps(meta)), **arrays)
            os.chmod(tmp, default_file_mode())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Estimates:
        """Read a file written by :meth:`save`; :class:`InputError` with one line when bad."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: estimates file not found")
        if path.stat().st_size == 0:
            raise InputError(f"{path}: empty estimates file (0 bytes; an interrupted copy or "
                             f"write?); {WHAT_ESTIMATES_ARE}")
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                arrays: dict[str, Any] = {name: np.array(data[name]) for name in _ARRAYS}
        except (zipfile.BadZipFile, EOFError, zlib.error):
            raise InputError(f"{path}: truncated or corrupt estimates file (not a complete "
                             f".npz); {WHAT_ESTIMATES_ARE}") from None
        except (OSError, ValueError, KeyError, json.JSONDecodeError):
            raise InputError(f"{path}: not an estimates file; {WHAT_ESTIMATES_ARE}") from None
        if not isinstance(meta, dict) or meta.get("format") != "handover.estimates/1":
            meta = meta if isinstance(meta, dict) else {}
            raise InputError(f"{path}: not an estimates file (format {meta.get('format')!r}); "
                             f"{WHAT_ESTIMATES_ARE}")
        try:
            fields: dict[str, Any] = {name: float(meta[name]) for name in _SCALARS}
            for name in _SCALARS:  # NaN = not estimated; a negative or infinite one is wrong
                if not (math.isnan(fields[name]) or 0 <= fields[name] < math.inf):
                    raise InputError(f"{path}: {name} {fields[name]} is not a physical value "
                                     f"(must be >= 0, or NaN = not estimated); "
                                     f"{WHAT_ESTIMATES_ARE}")
            fields.update(arrays)
            return cls(
                recording_id=meta["recording_id"],
                source=meta["source"],
                filling_class=meta["filling_class"],
                frame_rate_hz=meta["frame_rate_hz"],
                extra=meta.get("extra", {}),
                **fields,
            )
        except (KeyError, ValueError, TypeError) as exc:
            raise InputError(f"{path}: inconsistent estimates file ({exc})") from None
