"""A tiny real-layout CCM dataset built at test time, never committed.

Frames: our own synthetic demo recording (``recordings/demo``, H.264), its first
``N_FRAMES`` frames scaled to CCM's 1280×720. Calibration: the real CCM
pickles of ``../shared/corsmal/calibration`` (views 1 and 2). Annotations: real
rows of CORSMAL's official ``ccm_train_annotation.csv`` (header and lines read
from ``../shared``). Tests using it skip when ``../shared/corsmal`` is absent.

New layout (:func:`build_new_layout`)::

    ROOT/ccm_train_annotation.csv                 real header + the rows of GOOD, SHORT_VIEW2
    ROOT/train/view{1,2}/rgb/NNNNNN.mp4
    ROOT/train/view{1,2}/calib/NNNNNN.pickle      the real c1/c2 pickles

with the bad-input cases: ``MISSING_VIEW2`` (no view-2 video),
``SHORT_VIEW2`` (view 2 two frames shorter), ``UNANNOTATED`` (an id with no
row in the annotation file). Old layout (:func:`build_old_layout`):
``ROOT/C1/rgb/<stem>_c{1,2}.mp4`` + ``ROOT/C1/calib/c{1,2}_calib.pickle`` and
the official file at ``ROOT/annotations/ccm_train_annotation.csv``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
CORSMAL = REPO.parent / "shared" / "corsmal"
ANNOTATION = CORSMAL / "annotations" / "ccm_train_annotation.csv"
CALIBRATION = CORSMAL / "calibration"
DEMO = REPO / "recordings" / "demo" / "C4" / "rgb" / "s0_fi0_fu0_b0_l0"
N_FRAMES = 10
SIZE = (1280, 720)
GOOD = 12  # real ids of the official file: C5 wine glass, s2; C5 s0; C4 s0
SHORT_VIEW2 = 40
MISSING_VIEW2 = 41
UNANNOTATED = 999_999


def require_corsmal() -> None:
    """Skip the calling test when the real CCM files are not beside the repository."""
    if not (ANNOTATION.is_file() and (CALIBRATION / "c1_calib.pickle").is_file()):
        pytest.skip(f"real CCM files not found under {CORSMAL}")


def real_rows(ids: list[int]) -> tuple[str, list[str]]:
    """(header line, lines) of the official annotation file for recording ``ids``."""
    lines = ANNOTATION.read_text(encoding="utf-8-sig").splitlines()
    by_id = {int(line.split(",", 1)[0]): line for line in lines[1:] if line.strip()}
    return lines[0], [by_id[i] for i in ids]


def _frames(view: int, n: int) -> list[np.ndarray]:
    import av
    import cv2

    with av.open(f"{DEMO}_c{view}.mp4") as box:
        out = []
        for frame in box.decode(video=0):
            out.append(cv2.resize(frame.to_ndarray(format="rgb24"), SIZE,
                                  interpolation=cv2.INTER_LINEAR))  # fmt: skip
            if len(out) == n:
                break
    return out


def _write_video(path: Path, frames: list[np.ndarray]) -> None:
    from sim.synth.writer import VideoWriter

    with VideoWriter(path, SIZE[0], SIZE[1], "h264") as vw:
        for f in frames:
            vw.write(f)


def build_new_layout(root: Path) -> Path:
    """Write the new-layout dataset under ``root``; returns ``root``."""
    require_corsmal()
    frames = {v: _frames(v, N_FRAMES) for v in (1, 2)}
    header, rows = real_rows([GOOD, SHORT_VIEW2, MISSING_VIEW2])
    (root / "train").mkdir(parents=True)
    (root / "ccm_train_annotation.csv").write_text("\n".join([header, *rows]) + "\n")
    for index in (GOOD, SHORT_VIEW2, MISSING_VIEW2, UNANNOTATED):
        for v in (1, 2):
            if index == MISSING_VIEW2 and v == 2:
                continue
            name = f"{index:06d}"
            seq = frames[v][: N_FRAMES - 2] if index == SHORT_VIEW2 and v == 2 else frames[v]
            _write_video(root / "train" / f"view{v}" / "rgb" / f"{name}.mp4", seq)
            calib = root / "train" / f"view{v}" / "calib" / f"{name}.pickle"
            calib.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(CALIBRATION / f"c{v}_calib.pickle", calib)
    return root


def build_old_layout(root: Path) -> tuple[Path, str]:
    """Write an old-layout folder for the official row ``GOOD``; returns (root, recording id)."""
    from replay.ccm import parse_official_annotations

    require_corsmal()
    header, rows = real_rows([GOOD])
    row = parse_official_annotations("\n".join([header, *rows]), "fixture")[f"train/{GOOD:06d}"]
    cid, stem = str(row["container_id"]), str(row["sequence"])
    (root / "annotations").mkdir(parents=True)
    (root / "annotations" / "ccm_train_annotation.csv").write_text(
        "\n".join([header, *rows]) + "\n")
    for v in (1, 2):
        _write_video(root / cid / "rgb" / f"{stem}_c{v}.mp4", _frames(v, N_FRAMES))
        (root / cid / "calib").mkdir(parents=True, exist_ok=True)
        shutil.copyfile(CALIBRATION / f"c{v}_calib.pickle",
                        root / cid / "calib" / f"c{v}_calib.pickle")  # fmt: skip
    return root, f"{cid}/{stem}"
