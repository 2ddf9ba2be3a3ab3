"""Recording layout on disk (CCM-style) and the per-recording ground truth.

A dataset root holds one or more recordings in CCM's old layout::

    ROOT/
      annotations.csv                          one row per recording (CCM fields)
      annotations.json                         the same rows as JSON
      C1/rgb/s0_fi3_fu2_b0_l0_c1.mp4           view 1 (camera c1)
      C1/rgb/s0_fi3_fu2_b0_l0_c2.mp4           view 2 (camera c2)
      C1/calib/s0_fi3_fu2_b0_l0_c1_calib.pickle  CCM calibration pickle (+ .json twin)
      C1/gt/s0_fi3_fu2_b0_l0.npz               per-frame ground truth (synthetic only)

A recording id is ``"<container>/<stem>"``, e.g. ``"C1/s0_fi3_fu2_b0_l0"``.
Commands take a RECORDING argument that is either a dataset root holding
exactly one recording, any file of a recording, or ``ROOT/C1/s0_fi3_fu2_b0_l0``.

>>> RecordingPaths(Path("ds"), "C1", "s0_fi3_fu2_b0_l0").video(1).as_posix()
'ds/C1/rgb/s0_fi3_fu2_b0_l0_c1.mp4'
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay.containers import parse_ccm_name
from replay.errors import InputError
from replay.files import atomic_write_bytes as atomic_write_bytes  # re-exported (old home)

CAMERAS: tuple[int, int] = (1, 2)  # the stereo pair: CCM view 1 and view 2

ANNOTATION_FIELDS: tuple[str, ...] = (
    "recording_id", "container_id", "scenario", "sequence",
    "width_top_m", "width_bottom_m", "height_m", "capacity_ml", "container_mass_kg",
    "filling_type", "filling_level", "filling_density_g_per_ml", "filling_mass_kg", "mass_kg",
    "handover_start_frame", "handover_hand", "n_frames", "width_px", "height_px", "case",
)  # fmt: skip
"""Columns of ``annotations.csv``. ``scenario`` is 1 or 2 (file s0 / s1);
``handover_hand`` is ``left``/``right``; ``case`` says what the recording shows
(e.g. ``clear_region``, ``disjoint_regions``, ``no_region``, ``jug_crossing``)."""


@dataclasses.dataclass(frozen=True)
class RecordingPaths:
    """Where the files of one recording live."""

    root: Path
    container_id: str
    stem: str  # e.g. s0_fi3_fu2_b0_l0

    @property
    def recording_id(self) -> str:
        """``"<container>/<stem>"``."""
        return f"{self.container_id}/{self.stem}"

    def video(self, camera: int) -> Path:
        """The mp4 of camera ``camera`` (1 or 2)."""
        return self.root / self.container_id / "rgb" / f"{self.stem}_c{camera}.mp4"

    def calibration(self, camera: int) -> Path:
        """The CCM calibration pickle of camera ``camera``."""
        return self.root / self.container_id / "calib" / f"{self.stem}_c{camera}_calib.pickle"

    def calibration_json(self, camera: int) -> Path:
        """The JSON twin of :meth:`calibration`."""
        return self.calibration(camera).with_suffix(".json")

    @property
    def ground_truth(self) -> Path:
        """The per-frame ground-truth ``.npz`` (synthetic recordings)."""
        return self.root / self.container_id / "gt" / f"{self.stem}.npz"

    @property
    def annotations_csv(self) -> Path:
        """The dataset's annotation table."""
        return self.root / "annotations.csv"


def list_recordings(root: Path) -> list[RecordingPaths]:
    """Every recording under a dataset root (one per view-1 mp4), sorted by id."""
    found = []
    for mp4 in sorted(Path(root).glob("*/rgb/*_c1.mp4")):
        stem = mp4.name[: -len("_c1.mp4")]
        found.append(RecordingPaths(Path(root), mp4.parent.parent.name, stem))
    return found


def resolve_recording(arg: str | os.PathLike[str]) -> RecordingPaths:
    """Turn a RECORDING argument into its paths; :class:`InputError` when it names none."""
    path = Path(arg)
    if path.is_dir() and (path / "annotations.csv").exists() or path.is_dir() and any(
        path.glob("*/rgb/*_c1.mp4")
    ):
        recs = list_recordings(path)
        if len(recs) == 1:
            return recs[0]
        if not recs:
            raise InputError(f"{path}: no recording found (expected <container>/rgb/*_c1.mp4)")
        ids = ", ".join(r.recording_id for r in recs[:5])
        raise InputError(f"{path}: holds {len(recs)} recordings ({ids}, ...); name one")
    # ROOT/C1/s0_... or any file of the recording
    try:
        name = parse_ccm_name(path.name)
    except ValueError:
        raise InputError(
            f"{path}: not a recording (give a dataset folder, a video, or ROOT/C1/<stem>)"
        ) from None
    parent = path.parent
    if parent.name in ("rgb", "calib", "gt"):
        parent = parent.parent
    rec = RecordingPaths(parent.parent, parent.name, name.stem)
    if not rec.video(1).exists():
        raise InputError(f"{path}: recording video {rec.video(1)} not found")
    return rec


def read_annotations(root: Path) -> list[dict[str, Any]]:
    """Rows of ``annotations.csv`` with numbers converted; [] when the file is absent."""
    path = Path(root) / "annotations.csv"
    if not path.exists():
        return []
    rows = []
    with path.open(newline="") as f:
        for row in csv.DictReader(f):
            rows.append({k: _number(v) for k, v in row.items()})
    return rows


def annotation_for(rec: RecordingPaths) -> dict[str, Any] | None:
    """This recording's annotation row, or None: our ``annotations.csv``, else the official
    CCM annotation file of the root (``ccm_train_annotation.csv``, :mod:`replay.ccm`) matched
    on container and ``sS_fiF_fuU_bB_lL``."""
    for row in read_annotations(rec.root):
        if row.get("recording_id") == rec.recording_id:
            check_annotation_row(row, rec.annotations_csv, rec.recording_id)
            return row
    from replay.ccm import official_annotation_file, old_layout_row, read_official_annotations

    official = official_annotation_file(rec.root)
    if official is None:
        return None
    return old_layout_row(read_official_annotations(official), rec.container_id, rec.stem)


def check_annotation_row(row: dict[str, Any], path: Path, recording_id: str) -> None:
    """InputError (one line naming the file and the recording) for an annotation row a
    run would misread: a column missing from the row (fewer cells than the header), or a
    handover start frame that is not a whole number (-1 or empty: not annotated) or is at
    or past the recording's ``n_frames``."""
    missing = [k for k, v in row.items() if v is None]
    if missing:
        raise InputError(f"{path}: the row of {recording_id} has no {', '.join(missing)} "
                         "(fewer cells than the header); fix the row")  # fmt: skip
    start, n = row.get("handover_start_frame", ""), row.get("n_frames", "")
    if start == "" or start == -1:
        return
    if not isinstance(start, int) or start < 0:
        raise InputError(f"{path}: {recording_id}'s handover_start_frame {start!r} is not a "
                         "frame number; give one, or -1 if it is not annotated")  # fmt: skip
    if isinstance(n, int) and start >= n:
        raise InputError(f"{path}: {recording_id}'s handover_start_frame {start} is past its "
                         f"{n} frames (0-{n - 1}); fix the row")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class RecordingRef:
    """A recording of either layout as the simulator and the oracle need it: its id, its
    container (None when unknown), where its per-frame ground truth would be (synthetic
    recordings only), its annotation row (None when there is none) and the file that
    row comes from (or would)."""

    recording_id: str
    container_id: str | None
    ground_truth: Path
    annotation: dict[str, Any] | None
    annotation_source: Path


def locate_recording(arg: str | os.PathLike[str]) -> RecordingRef:
    """Resolve a RECORDING argument of either layout: the old one (:func:`resolve_recording`,
    ``ROOT/C1/<stem>``) or CCM's new one (``ROOT/<split>/NNNNNN``, :mod:`replay.ccm`),
    annotated by ``annotations.csv`` or the official ``ccm_<split>_annotation.csv``.
    Reads no video. :class:`InputError` (one line) when ``arg`` names no recording."""
    from replay.ccm import SplitRecordingPaths, official_annotation_file, split_layout

    path = Path(arg)
    new = split_layout(path)
    if new is not None:
        split, index = new
        paths = SplitRecordingPaths(split, index)
        if not paths.video(1).exists() and not paths.ground_truth.exists():
            raise InputError(f"{path}: recording video {paths.video(1)} not found")
        row = paths.annotation()
        source = paths.annotation_file or split.parent / f"ccm_{split.name}_annotation.csv"
        container = None if row is None else str(row["container_id"])
        return RecordingRef(paths.recording_id, container, paths.ground_truth, row, source)
    rec = resolve_recording(path)
    row = annotation_for(rec)
    source = rec.annotations_csv
    if not source.exists():
        source = official_annotation_file(rec.root) or source
    return RecordingRef(rec.recording_id, rec.container_id, rec.ground_truth, row, source)


def write_annotations(root: Path, rows: list[dict[str, Any]]) -> None:
    """Write ``annotations.csv`` and ``annotations.json`` atomically, rows sorted by id."""
    rows = sorted(rows, key=lambda r: str(r["recording_id"]))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(ANNOTATION_FIELDS), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: row.get(k, "") for k in ANNOTATION_FIELDS})
    atomic_write_bytes(Path(root) / "annotations.csv", buf.getvalue().encode())
    atomic_write_bytes(
        Path(root) / "annotations.json", json.dumps(rows, indent=1, sort_keys=True).encode()
    )


def _number(text: str | None) -> Any:
    if text is None:  # a cell the row lacks (csv.DictReader fills them with None)
        return None
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


@dataclasses.dataclass(frozen=True)
class GroundTruth:
    """Per-frame ground truth of a synthetic recording (T frames, views (1, 2)).

    Arrays: ``container_pose`` (T, 7) world x, y, z of the centroid + quaternion
    xyzw; ``jug_pose`` (T, 7); ``hands_m`` (T, 2, 21, 3) (left, right);
    ``hands_px`` (T, 2 views, 2 hands, 21, 2); ``hands_visible`` (T, 2, 2, 21)
    bool; ``container_masks``/``jug_masks`` (T, 2, H, W) bool (stored
    bit-packed); ``container_points_m`` (N, 3) true surface points in the
    container frame (centroid-relative, z up); ``width_profile_m`` (H, 2)
    rows (z_m, radius_m), container frame.
    """

    container_pose: NDArray[np.float64]
    jug_pose: NDArray[np.float64]
    hands_m: NDArray[np.float64]
    hands_px: NDArray[np.float64]
    hands_visible: NDArray[np.bool_]
    container_masks: NDArray[np.bool_]
    jug_masks: NDArray[np.bool_]
    container_points_m: NDArray[np.float64]
    width_profile_m: NDArray[np.float64]

    @property
    def n_frames(self) -> int:
        """Number of frames T."""
        return int(self.container_pose.shape[0])

    def save(self, path: Path) -> None:
        """Write a compressed ``.npz`` atomically (masks bit-packed)."""
        shape = self.container_masks.shape
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            format=np.array("handover.gt/1"),
            mask_shape=np.array(shape),
            container_masks=np.packbits(self.container_masks.astype(bool), axis=-1),
            jug_masks=np.packbits(self.jug_masks.astype(bool), axis=-1),
            **{
                f.name: getattr(self, f.name)
                for f in dataclasses.fields(self)
                if f.name not in ("container_masks", "jug_masks")
            },
        )
        atomic_write_bytes(Path(path), buf.getvalue())

    @classmethod
    def load(cls, path: Path, masks: bool = True) -> GroundTruth:
        """Read a file written by :meth:`save`; ``masks=False`` skips unpacking masks."""
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: ground-truth file not found")
        try:
            with np.load(path, allow_pickle=False) as data:
                if str(data["format"]) != "handover.gt/1":
                    raise InputError(f"{path}: not a ground-truth file")
                shape = tuple(int(v) for v in data["mask_shape"])
                fields: dict[str, Any] = {}
                for f in dataclasses.fields(cls):
                    if f.name in ("container_masks", "jug_masks"):
                        if masks:
                            fields[f.name] = np.unpackbits(
                                data[f.name], axis=-1, count=shape[-1]
                            ).astype(bool)
                        else:
                            fields[f.name] = np.zeros((shape[0], shape[1], 0, 0), bool)
                    else:
                        fields[f.name] = np.array(data[f.name])
        except (OSError, ValueError, KeyError) as exc:
            raise InputError(f"{path}: unreadable ground-truth file ({exc})") from None
        return cls(**fields)
