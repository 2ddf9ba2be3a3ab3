"""Open a stereo recording (CCM old or new layout, or ours) and decode its frames.

Layouts (DESIGN §6):

* old / ours: ``ROOT/C1/rgb/s0_fi3_fu2_b0_l0_c{1,2}.mp4`` with
  ``ROOT/C1/calib/<stem>_c{1,2}_calib.pickle`` (or the ``.json`` twin), ground
  truth in ``ROOT/C1/gt/<stem>.npz`` — resolved by
  :func:`replay.dataset.resolve_recording`;
* new: ``ROOT/{train,test_pub,test_priv}/view{1..4}/{rgb,calib}/NNNNNN.{mp4,pickle}``;
  the RECORDING argument is ``ROOT/<split>/NNNNNN``, any file of it, or
  ``ROOT/<split>`` holding exactly one id. The annotation row comes from the
  official ``ccm_<split>_annotation.csv`` (:mod:`replay.ccm`), which also
  annotates old-layout folders that have no ``annotations.csv`` of ours.

What is wrong but lets a run go on is kept in :attr:`Recording.warnings` as
``name: message`` lines (``views_differ_in_length``, said on stderr when the
recording is opened; ``annotation_missing``): perception prints the rest and
logs them all as events. A view that is missing or
unreadable stops the run (:class:`InputError`, one line).

Frames are decoded with PyAV (threaded) and yielded as
``(frame_index, view1_bgr, view2_bgr)`` ``uint8 (H, W, 3)`` arrays.

>>> from pathlib import Path
>>> split_layout(Path("ds/train/view1/rgb/000012.mp4"))
(PosixPath('ds/train'), '000012')
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from replay.calibration import CameraCalibration, load_calibration
from replay.ccm import SplitRecordingPaths, split_layout
from replay.dataset import GroundTruth, RecordingPaths, annotation_for, resolve_recording
from replay.errors import InputError
from replay.schema import FRAME_RATE_HZ


@dataclasses.dataclass(frozen=True)
class Recording:
    """A stereo recording: its two videos, calibrations and optional ground truth.

    ``container_id`` is known for the old layout (the folder) and from the
    annotation row; ``annotation`` is the ``annotations.csv`` row or None.
    """

    recording_id: str
    videos: tuple[Path, Path]
    calibrations: tuple[CameraCalibration, CameraCalibration]
    ground_truth_path: Path | None
    annotation: dict[str, Any] | None
    container_id: str | None
    n_frames: int
    width_px: int
    height_px: int
    frame_rate_hz: float
    codec: str
    keypoint_dirs: tuple[Path | None, Path | None] = (None, None)
    warnings: tuple[str, ...] = ()
    frames_per_view: tuple[int, int] = (0, 0)

    @property
    def is_render(self) -> bool:
        """Whether this is one of our generator's renders: it has a ground-truth file (a
        real CCM folder never does)."""
        return self.ground_truth_path is not None

    def ground_truth(self, masks: bool = False) -> GroundTruth | None:
        """The ground truth record, or None when the recording has none."""
        if self.ground_truth_path is None:
            return None
        return GroundTruth.load(self.ground_truth_path, masks=masks)


def _calibration(pickle_path: Path, camera: int) -> CameraCalibration:
    json_path = pickle_path.with_suffix(".json")
    shared = pickle_path.with_name(f"c{camera}_calib.pickle")  # one per container folder
    for cand in (pickle_path, json_path, shared):
        if cand.exists():
            return load_calibration(cand)
    raise InputError(f"{pickle_path}: calibration of view {camera} not found (nor its .json "
                     f"twin, nor {shared.name}); a stereo recording needs both views calibrated")


def probe_video(path: Path) -> tuple[int, int, int, float, str]:
    """(n_frames, width, height, frame rate Hz, codec name) of an mp4; InputError when bad."""
    import av

    try:
        with av.open(str(path)) as box:
            stream = box.streams.video[0]
            n = int(stream.frames or 0)
            if n == 0:  # container without a frame count: count packets
                n = sum(1 for p in box.demux(stream) if p.size)
            rate = float(stream.average_rate or FRAME_RATE_HZ)
            return (
                n,
                stream.codec_context.width,
                stream.codec_context.height,
                rate,
                stream.codec_context.name,
            )
    except (av.FFmpegError, IndexError, OSError) as exc:
        raise InputError(f"{path}: not a readable video ({exc})") from None


def _finish(
    rid: str,
    videos: tuple[Path, Path],
    calibs: tuple[Path, Path],
    gt: Path | None,
    annotation: dict[str, Any] | None,
    container: str | None,
    keypoint_dirs: tuple[Path | None, Path | None],
    annotation_source: str = "annotations.csv",
) -> Recording:
    for cam, v in enumerate(videos, start=1):
        if not v.exists():
            raise InputError(f"{v}: view {cam} video not found; a stereo recording needs "
                             "views 1 and 2")  # fmt: skip
    n1, w, h, rate, codec = probe_video(videos[0])
    n2, w2, h2, _, _ = probe_video(videos[1])
    if (w, h) != (w2, h2):
        raise InputError(f"{videos[1]}: size {w2}x{h2} differs from view 1's {w}x{h}")
    if min(n1, n2) == 0:
        empty = videos[0] if n1 == 0 else videos[1]
        raise InputError(f"{empty}: the video has no frame")
    warnings = []
    differ = check_view_lengths(videos, n1, n2)
    if differ is not None:
        warnings.append(f"views_differ_in_length: {differ}")
    if annotation is None:
        warnings.append(f"annotation_missing: no row for {rid} in {annotation_source}; the "
                        "ground truth (dimensions, masses, filling) is unknown, so nothing "
                        "is scored against it")  # fmt: skip
    cals = tuple(dataclasses.replace(_calibration(c, cam), width_px=w, height_px=h)
                 for cam, c in enumerate(calibs, start=1))  # fmt: skip
    return Recording(
        recording_id=rid,
        videos=videos,
        calibrations=(cals[0], cals[1]),
        ground_truth_path=gt if gt is not None and gt.exists() else None,
        annotation=annotation,
        container_id=container,
        n_frames=min(n1, n2),
        width_px=w,
        height_px=h,
        frame_rate_hz=rate,
        codec=codec,
        keypoint_dirs=keypoint_dirs,
        warnings=tuple(warnings),
        frames_per_view=(n1, n2),
    )


MAX_VIEW_LENGTH_DIFF_FRAMES = 2
"""Views this many frames apart or less (a real camera dropping a frame at the end) are
used up to the shorter with a warning; more is an error (a cut or broken video)."""


def check_view_lengths(videos: tuple[Path, Path], n1: int, n2: int) -> str | None:
    """Never drop frames silently: views of different lengths give a one-line warning on
    stderr (≤ :data:`MAX_VIEW_LENGTH_DIFF_FRAMES` apart; returned, for the log's
    ``views_differ_in_length`` event) or an :class:`InputError`. None when equal."""
    if n1 == n2:
        return None
    longer, n_long, n_short = (videos[0], n1, n2) if n1 > n2 else (videos[1], n2, n1)
    msg = (f"{longer}: {n_long} frames, but the other view has {n_short}; "
           f"view 1 has {n1}, view 2 has {n2}")
    if n_long - n_short > MAX_VIEW_LENGTH_DIFF_FRAMES:
        raise InputError(f"{msg}: the two views must cover the same frames (a cut or broken "
                         "video?); re-export or trim both to the same length")
    warning = f"{msg}: using the first {n_short} frames of both ({n_long - n_short} dropped)"
    print(f"warning: {warning}", file=sys.stderr)
    return warning


def open_recording(arg: str | os.PathLike[str]) -> Recording:
    """Resolve a RECORDING argument (either layout) and probe its videos and calibrations."""
    path = Path(arg)
    if not path.exists() and not path.parent.exists():
        raise InputError(f"{path}: no such file or folder")
    new = split_layout(path)
    if new is not None:
        split, rid = new
        paths = SplitRecordingPaths(split, rid)
        kps = tuple(d if d.is_dir() else None for d in (paths.openpose_dir(v) for v in (1, 2)))
        ann_file = paths.annotation_file
        row = paths.annotation()
        return _finish(
            paths.recording_id,
            (paths.video(1), paths.video(2)),
            (paths.calibration(1), paths.calibration(2)),
            paths.ground_truth,
            row,
            None if row is None else str(row["container_id"]),
            (kps[0], kps[1]),
            str(ann_file or f"{split.parent}/ccm_{split.name}_annotation.csv (absent)"),
        )
    rec: RecordingPaths = resolve_recording(path)
    row = annotation_for(rec)
    kps = tuple(
        d if d.is_dir() else None
        for d in (rec.root / rec.container_id / "openpose" / f"{rec.stem}_c{c}" for c in (1, 2))
    )
    return _finish(
        rec.recording_id,
        (rec.video(1), rec.video(2)),
        (rec.calibration(1), rec.calibration(2)),
        rec.ground_truth,
        row,
        rec.container_id,
        (kps[0], kps[1]),
        str(rec.annotations_csv),
    )


def _decode(path: Path, threads: int) -> Generator[NDArray[np.uint8], None, None]:
    import av

    with av.open(str(path)) as box:
        stream = box.streams.video[0]
        stream.thread_type = "AUTO"
        stream.codec_context.thread_count = threads
        for frame in box.decode(stream):
            # PyAV types to_ndarray for every format; bgr24 is uint8
            yield cast(NDArray[np.uint8], frame.to_ndarray(format="bgr24"))


def iter_frames(
    rec: Recording, start: int = 0, stop: int | None = None, threads: int = 2
) -> Iterator[tuple[int, NDArray[np.uint8], NDArray[np.uint8]]]:
    """Decode both views in lockstep: (frame index, view-1 BGR, view-2 BGR), frames
    ``start`` ≤ i < ``stop`` (default: all)."""
    stop = rec.n_frames if stop is None else min(stop, rec.n_frames)
    a, b = _decode(rec.videos[0], threads), _decode(rec.videos[1], threads)
    try:
        for i, (f1, f2) in enumerate(zip(a, b, strict=False)):
            if i >= stop:
                break
            if i >= start:
                yield i, f1, f2
    finally:
        a.close()
        b.close()


def codec_for_log(rec: Recording) -> str | None:
    """The RunLog codec name of the recording's videos (``av1``/``h264``) or None."""
    name = rec.codec
    if name == "h264":
        return "h264"
    if name in ("av1", "libdav1d", "libaom-av1"):
        return "av1"
    return None
