"""CORSMAL's official CCM annotation file and the CCM release's new folder layout.

The annotation file of the CCM training set (``ccm_train_annotation.csv``, from
CORSMAL's challenge evaluation toolkit; 684 recordings) has one row per
recording with the columns of :data:`OFFICIAL_COLUMNS`: lengths in mm (−1 when
not defined, e.g. the depth of a round cup), capacity in mL, masses in g,
filling type 0 none / 1 pasta / 2 rice / 3 water, filling level 0 empty /
1 half-full / 2 full, background and illumination 0/1, and handover start
frame, timestamp and hand (−1 when not annotated, as in every row of the
public training file). :func:`parse_official_annotations` turns them into our
annotation rows (``replay.dataset.ANNOTATION_FIELDS``: metres, kg, the
filling's name and level fraction) keyed by recording id.

New layout (DESIGN §6)::

    ROOT/ccm_train_annotation.csv              (or ROOT/annotations/…, ROOT/train/…)
    ROOT/train/view1/rgb/000012.mp4            view 1 of recording 12
    ROOT/train/view1/calib/000012.pickle       its CCM calibration pickle
    ROOT/train/view2/…                         view 2 (views 3 and 4 are not used here)

A new-layout recording id is ``"<split>/NNNNNN"`` (``"train/000012"``). The
row's scenario, filling, level, background and illumination also give the
recording's old-layout name ``sS_fiF_fuU_bB_lL`` (``sequence``), so the same
file annotates an old-layout folder ``ROOT/C1/rgb/<stem>_c1.mp4`` too.

Container ids: CCM's 1–6 are the paper's C1–C6 (same dimensions as
``replay.containers.CONTAINERS``); CCM's 7–9 (food boxes) and the test
containers 10–15 are not in our catalogue and are named ``CCM7`` … ``CCM15``
(the paper's "C7"/"C8", beer cup and cocktail glass, are other containers).

>>> rows = parse_official_annotations(
...     "id,container id,scenario,background,illumination,width at the top,"
...     "width at the bottom,height,depth,container capacity,container mass,filling type,"
...     "filling level,filling density,filling mass,object mass,handover starting frame,"
...     "handover start timestamp,handover hand\\n"
...     "12,1,0,1,0,98.0,61.0,119.0,-1.0,520.0,10.0,3,2,1.0,468.0,478.0,-1,-1,-1\\n", "x.csv")
>>> r = rows["train/000012"]
>>> r["container_id"], r["sequence"], r["mass_kg"], r["filling_type"], r["filling_level"]
('C1', 's0_fi3_fu2_b1_l0', 0.478, 'water', 0.9)
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import re
from pathlib import Path
from typing import Any

from replay.containers import FILLING_LEVELS, FILLING_TYPES
from replay.errors import InputError

SPLITS: tuple[str, ...] = ("train", "test_pub", "test_priv")
OFFICIAL_COLUMNS: tuple[str, ...] = (
    "id", "container id", "scenario", "background", "illumination",
    "width at the top", "width at the bottom", "height", "depth",
    "container capacity", "container mass", "filling type", "filling level",
    "filling density", "filling mass", "object mass",
    "handover starting frame", "handover start timestamp", "handover hand",
)  # fmt: skip
_INDEX = re.compile(r"^\d{6}$")
_HANDS = {"l": "left", "left": "left", "r": "right", "right": "right"}


def ccm_container_id(number: int) -> str:
    """Our id of CCM container ``number``: ``C1``…``C6`` (the paper's), else ``CCM<n>``."""
    return f"C{number}" if 1 <= number <= 6 else f"CCM{number}"


def container_number(container_id: str) -> int | None:
    """Inverse of :func:`ccm_container_id` (also accepts a bare ``"3"``); None otherwise."""
    m = re.fullmatch(r"(?:C|CCM)?(\d+)", container_id)
    return int(m.group(1)) if m else None


def _mm(value: float) -> float:
    return math.nan if value < 0 else round(value / 1000.0, 6)


def parse_official_annotations(
    text: str, source: str, split: str = "train"
) -> dict[str, dict[str, Any]]:
    """Rows of an official CCM annotation CSV as our annotation rows, by recording id
    (``"<split>/NNNNNN"``). :class:`InputError` (file, line, column) when malformed."""
    reader = csv.DictReader(io.StringIO(text))
    header = [h.strip() for h in reader.fieldnames or []]
    missing = [c for c in OFFICIAL_COLUMNS if c not in header]
    if missing:
        raise InputError(f"{source}: not a CCM annotation file (missing columns: "
                         f"{', '.join(missing)})")  # fmt: skip
    out: dict[str, dict[str, Any]] = {}
    for line, raw in enumerate(reader, start=2):
        row = {k.strip(): (v or "").strip() for k, v in raw.items() if k is not None}
        try:
            num = {c: float(row[c]) for c in OFFICIAL_COLUMNS if c != "handover hand"}
        except ValueError as exc:
            raise InputError(f"{source}:{line}: {exc}") from None
        ftype, level = int(num["filling type"]), int(num["filling level"])
        if not (0 <= ftype < len(FILLING_TYPES) and 0 <= level < len(FILLING_LEVELS)):
            raise InputError(f"{source}:{line}: filling type {ftype} / level {level} out of range")
        index = int(num["id"])
        rid = f"{split}/{index:06d}"
        if rid in out:
            raise InputError(f"{source}:{line}: recording id {index} appears twice")
        s, b, lighting = int(num["scenario"]), int(num["background"]), int(num["illumination"])
        start = int(num["handover starting frame"])
        stamp = num["handover start timestamp"]
        hand = _HANDS.get(row["handover hand"].lower())
        out[rid] = {
            "recording_id": rid,
            "ccm_index": index,
            "container_id": ccm_container_id(int(num["container id"])),
            "scenario": s + 1,  # ours: 1 = file s0 (on the table), 2 = s1, 3 = s2
            "sequence": f"s{s}_fi{ftype}_fu{level}_b{b}_l{lighting}",
            "background": b,
            "illumination": lighting,
            "width_top_m": _mm(num["width at the top"]),
            "width_bottom_m": _mm(num["width at the bottom"]),
            "height_m": _mm(num["height"]),
            "depth_m": _mm(num["depth"]),
            "capacity_ml": num["container capacity"],
            "container_mass_kg": round(num["container mass"] / 1000.0, 6),
            "filling_type": FILLING_TYPES[ftype],
            "filling_level": FILLING_LEVELS[level],
            "filling_density_g_per_ml": num["filling density"],
            "filling_mass_kg": round(num["filling mass"] / 1000.0, 6),
            "mass_kg": round(num["object mass"] / 1000.0, 6),
            "handover_start_frame": start if start >= 0 else None,
            "handover_start_s": stamp if stamp >= 0 else None,
            "handover_hand": hand,
            "source": "ccm_annotation",
        }
    return out


def read_official_annotations(path: Path, split: str = "train") -> dict[str, dict[str, Any]]:
    """:func:`parse_official_annotations` of a file; :class:`InputError` when unreadable."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise InputError(f"{path}: cannot read the annotation file ({exc.strerror})") from None
    return parse_official_annotations(text, str(path), split)


def official_annotation_file(folder: Path, split: str = "train") -> Path | None:
    """The official annotation file of a dataset folder (a CCM root, a split folder or an
    old-layout root): ``ccm_<split>_annotation.csv`` in it, its ``annotations/`` or, for a
    split folder, its parent."""
    folder = Path(folder)
    name = f"ccm_{split}_annotation.csv"
    for base in (folder, folder.parent) if folder.name in SPLITS else (folder,):
        for cand in (base / name, base / "annotations" / name):
            if cand.is_file():
                return cand
    return None


def old_layout_row(
    rows: dict[str, dict[str, Any]], container_id: str, stem: str
) -> dict[str, Any] | None:
    """The official row of old-layout recording ``<container>/<stem>`` (matched on container
    number and ``sS_fiF_fuU_bB_lL``), as a row with our old-layout recording id."""
    number = container_number(container_id)
    for row in rows.values():
        if row["sequence"] == stem and container_number(row["container_id"]) == number:
            return {**row, "recording_id": f"{container_id}/{stem}",
                    "ccm_recording_id": row["recording_id"]}  # fmt: skip
    return None


@dataclasses.dataclass(frozen=True)
class SplitRecordingPaths:
    """Where the files of one new-layout recording live (``split_dir/view{v}/…``)."""

    split_dir: Path
    index: str  # NNNNNN

    @property
    def recording_id(self) -> str:
        """``"<split>/NNNNNN"``."""
        return f"{self.split_dir.name}/{self.index}"

    @property
    def root(self) -> Path:
        """The dataset root above the split folder."""
        return self.split_dir.parent

    def video(self, camera: int) -> Path:
        """The mp4 of view ``camera``."""
        return self.split_dir / f"view{camera}" / "rgb" / f"{self.index}.mp4"

    def calibration(self, camera: int) -> Path:
        """The CCM calibration pickle of view ``camera``."""
        return self.split_dir / f"view{camera}" / "calib" / f"{self.index}.pickle"

    def openpose_dir(self, camera: int) -> Path:
        """Where OpenPose JSON of view ``camera`` would be."""
        return self.split_dir / f"view{camera}" / "openpose" / self.index

    @property
    def ground_truth(self) -> Path:
        """Per-frame ground truth (a synthetic recording in this layout); CCM has none."""
        return self.split_dir / "gt" / f"{self.index}.npz"

    @property
    def annotation_file(self) -> Path | None:
        """The official annotation file, if the dataset has one."""
        return official_annotation_file(self.split_dir, self.split_dir.name)

    def annotation(self) -> dict[str, Any] | None:
        """This recording's official annotation row, or None (no file, or no row)."""
        path = self.annotation_file
        if path is None:
            return None
        return read_official_annotations(path, self.split_dir.name).get(self.recording_id)


def is_split_dir(path: Path) -> bool:
    """True when ``path`` is a new-layout split folder (``view1/rgb`` inside)."""
    return (Path(path) / "view1" / "rgb").is_dir()


def list_split_recordings(split_dir: Path) -> list[SplitRecordingPaths]:
    """Every recording of a split folder that has a view-1 or view-2 video, sorted."""
    split_dir = Path(split_dir)
    ids = {p.stem for v in (1, 2) for p in (split_dir / f"view{v}" / "rgb").glob("*.mp4")
           if _INDEX.match(p.stem)}  # fmt: skip
    return [SplitRecordingPaths(split_dir, i) for i in sorted(ids)]


def split_dirs(root: Path) -> list[Path]:
    """The split folders of a new-layout root (or ``root`` itself when it is one)."""
    root = Path(root)
    if is_split_dir(root):
        return [root]
    return [root / s for s in SPLITS if is_split_dir(root / s)]


def split_layout(path: Path) -> tuple[Path, str] | None:
    """(split folder, NNNNNN id) when ``path`` names a new-layout recording
    (``ROOT/<split>/NNNNNN``, any file of it, or a split folder holding exactly one id);
    None when it is not one. :class:`InputError` for a split folder of none or several."""
    path = Path(path)
    parts = path.parts
    stem = path.name.split(".")[0]
    if _INDEX.match(stem):
        # .../<split>/view1/rgb/NNNNNN.mp4 or .../<split>/NNNNNN
        for up in (path.parent.parent.parent, path.parent):
            if up.name in SPLITS or (up / "view1" / "rgb").is_dir():
                return up, stem
        if len(parts) >= 4 and parts[-4] in SPLITS:
            return Path(*parts[:-3]), stem
    if path.name in SPLITS or (path / "view1" / "rgb").is_dir():
        ids = sorted(p.stem for p in (path / "view1" / "rgb").glob("*.mp4"))
        if len(ids) == 1:
            return path, ids[0]
        if not ids:
            raise InputError(f"{path}: no recording in view1/rgb/")
        raise InputError(
            f"{path}: holds {len(ids)} recordings ({', '.join(ids[:5])}, ...); name one"
        )
    return None
