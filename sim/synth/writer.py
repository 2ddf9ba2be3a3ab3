"""Writing a synthetic recording: H.264 or AV1 video, CCM calibration pickles + JSON, ground truth.

Every file is written to a temporary name in its folder and renamed when
complete, so an interrupted run never leaves a half file under the final name.

Video (mp4, yuv420p, 30 fps, a key frame every second so it seeks, constant
quality, no frame reordering: decode order = presentation order, so every
sample can be logged at its own frame):

* ``h264`` (default): libx264, no B-frames, a fixed thread count (the bytes do
  not depend on the machine's cores). What the field's tools read: OpenCV's
  ``cv2.VideoCapture`` (opencv-python-headless, which all CORSMAL code uses)
  decodes it, while it reads no frame of AV1.
* ``av1``: SVT-AV1, low-delay prediction. Smaller and decoded by the Rerun
  viewer without an FFmpeg executable, but unreadable by OpenCV's wheels.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay.calibration import CameraCalibration, write_calibration_json, write_ccm_pickle
from replay.dataset import RecordingPaths, atomic_write_bytes
from replay.schema import FRAME_RATE_HZ

FPS = FRAME_RATE_HZ
KEYINT = FRAME_RATE_HZ  # a key frame every second
AV1_CRF = 40
H264_CRF = 23
H264_THREADS = 2  # fixed: x264's bytes depend on its thread count
CODECS: tuple[str, ...] = ("h264", "av1")
DEFAULT_CODEC = "h264"


class VideoWriter:
    """Streams RGB frames (H, W, 3) uint8 into an mp4 written atomically on :meth:`close`.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with VideoWriter(d / "v.mp4", 64, 48) as vw:
    ...     for i in range(3):
    ...         vw.write(np.full((48, 64, 3), 40 * i, np.uint8))
    >>> (d / "v.mp4").stat().st_size > 0
    True
    """

    def __init__(
        self,
        path: Path,
        width_px: int,
        height_px: int,
        codec: str = DEFAULT_CODEC,
        crf: int | None = None,
    ) -> None:
        import av

        if codec not in CODECS:
            raise ValueError(f"codec {codec!r}: use one of {', '.join(CODECS)}")
        os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1: errors only
        self.codec = codec
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=self.path.name, suffix=".tmp")
        os.close(fd)
        self._tmp = Path(tmp)
        self._out = av.open(str(self._tmp), "w", format="mp4")
        if codec == "av1":
            stream = self._out.add_stream("libsvtav1", rate=FPS)
            stream.options = {
                "preset": "10",
                "crf": str(AV1_CRF if crf is None else crf),
                "svtav1-params": f"keyint={KEYINT}:scd=0:pred-struct=1:lp=1",
            }
        else:
            stream = self._out.add_stream("libx264", rate=FPS)
            stream.options = {
                "preset": "veryfast",
                "crf": str(H264_CRF if crf is None else crf),
                "g": str(KEYINT),
                "keyint_min": str(KEYINT),
                "sc_threshold": "0",
                "bf": "0",
                "threads": str(H264_THREADS),
            }
        stream.width, stream.height, stream.pix_fmt = width_px, height_px, "yuv420p"
        self._stream = stream
        self.n_frames = 0

    def write(self, rgb: NDArray[np.uint8]) -> None:
        """Encode one frame."""
        import av

        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        for packet in self._stream.encode(frame):
            self._out.mux(packet)
        self.n_frames += 1

    def close(self) -> None:
        """Flush the encoder, finish the file and rename it into place."""
        for packet in self._stream.encode(None):
            self._out.mux(packet)
        self._out.close()
        os.chmod(self._tmp, 0o644)
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        """Drop the partial file."""
        try:
            self._out.close()
        finally:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_calibrations(rec: RecordingPaths, cams: tuple[CameraCalibration, ...]) -> None:
    """CCM pickle + JSON twin for each camera (1, 2) of a recording."""
    for i, cam in enumerate(cams, start=1):
        cfw = cam.camera_from_world
        write_ccm_pickle(rec.calibration(i), cam.k, cfw[:3, :3], cfw[:3, 3])
        write_calibration_json(rec.calibration_json(i), cam)


def sidecar_path(rec: RecordingPaths) -> Path:
    """Per-recording JSON (annotation row + generation details) beside the ground truth."""
    return rec.ground_truth.with_suffix(".json")


def write_sidecar(rec: RecordingPaths, doc: dict[str, Any]) -> None:
    """Write the sidecar JSON atomically."""
    atomic_write_bytes(
        sidecar_path(rec), (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode()
    )


def read_sidecar(rec: RecordingPaths) -> dict[str, Any] | None:
    """The sidecar JSON, or None when absent/unreadable."""
    try:
        doc = json.loads(sidecar_path(rec).read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def is_complete(rec: RecordingPaths) -> bool:
    """True when every output file of the recording exists (the sidecar is written last)."""
    files = [rec.ground_truth, sidecar_path(rec)]
    for cam in (1, 2):
        files += [rec.video(cam), rec.calibration(cam), rec.calibration_json(cam)]
    return all(f.is_file() and f.stat().st_size > 0 for f in files)
