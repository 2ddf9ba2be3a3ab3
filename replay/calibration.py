"""Camera calibration files: CCM pickles (read safely), JSON twins, writers.

A CCM calibration pickle (DESIGN §6) is a list whose ``[0]`` maps
``'rgb'``/``'ir1'``/``'ir2'`` to 3×3 intrinsics and whose ``[1]`` maps the
same keys to ``{'rvec': 3×3 rotation, 'tvec': 3×1 m, 'projMatrix': 3×4}``,
the board → camera extrinsics. Pickles can run code, so they are read with a
restricted unpickler that reconstructs only numpy arrays, dtypes and plain
containers; a pickle naming anything else (``os.system``, ``builtins.eval``)
is refused with :class:`~replay.errors.InputError` before anything runs.

The world frame is the calibration board (z up); ``world_from_camera`` is
the inverse of the board → camera transform.

:class:`CameraCalibration` is the one camera record of the project: the readers
of CCM pickles return it, perception projects with it, and the logs take it as
the value of a ``CALIBRATION`` entity (:data:`replay.schema.CAMERA`; the logs
keep ``k``, ``world_from_camera`` and the size, and a log read back rebuilds
``projection`` from them, :func:`from_world_from_camera`).

>>> import numpy as np, tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> K = np.array([[900.0, 0, 640], [0, 900, 360], [0, 0, 1]])
>>> _ = write_ccm_pickle(d / "c1_calib.pickle", K, np.eye(3), np.array([0.0, 0, 1]))
>>> cal = load_calibration(d / "c1_calib.pickle")
>>> cal.world_from_camera[2, 3], cal.width_px
(np.float64(-1.0), 1280)
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from replay.errors import InputError
from replay.files import atomic_write_bytes

FloatArray = NDArray[np.float64]

CCM_WIDTH_PX = 1280
CCM_HEIGHT_PX = 720
JSON_FORMAT = "handover.calibration/1"


@dataclasses.dataclass(frozen=True)
class CameraCalibration:
    """One pinhole camera (no distortion).

    ``k`` (3, 3) px; ``world_from_camera`` (4, 4) m, camera axes x right,
    y down, z forward (OpenCV); ``projection`` (3, 4) = K [R | t] mapping
    homogeneous world points to pixels; image size in px.
    """

    k: FloatArray
    world_from_camera: FloatArray
    projection: FloatArray
    width_px: int = CCM_WIDTH_PX
    height_px: int = CCM_HEIGHT_PX

    @property
    def camera_from_world(self) -> FloatArray:
        """Inverse of :attr:`world_from_camera` (the board → camera extrinsics), 4×4."""
        return invert_rigid(self.world_from_camera)

    @property
    def center_m(self) -> FloatArray:
        """Camera centre in the world frame, m (3,)."""
        return np.asarray(self.world_from_camera[:3, 3], dtype=np.float64)

    def project(self, points_m: FloatArray) -> FloatArray:
        """Project world points (N, 3) m to pixels (N, 2); NaN behind the camera."""
        pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        h = pts @ self.projection[:, :3].T + self.projection[:, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = h[:, :2] / h[:, 2:3]
        uv[h[:, 2] <= 0] = np.nan
        return uv


def invert_rigid(t: FloatArray) -> FloatArray:
    """Inverse of a 4×4 rigid transform."""
    r = t[:3, :3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t[:3, 3]
    return out


def from_extrinsics(
    k: FloatArray,
    rotation: FloatArray,
    translation_m: FloatArray,
    width_px: int = CCM_WIDTH_PX,
    height_px: int = CCM_HEIGHT_PX,
) -> CameraCalibration:
    """Build a calibration from K and the board → camera rotation (3×3) and translation (m)."""
    k = np.asarray(k, dtype=np.float64).reshape(3, 3)
    r = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    t = np.asarray(translation_m, dtype=np.float64).reshape(3)
    cam_from_world = np.eye(4)
    cam_from_world[:3, :3] = r
    cam_from_world[:3, 3] = t
    projection = k @ cam_from_world[:3, :]
    return CameraCalibration(k, invert_rigid(cam_from_world), projection, width_px, height_px)


def from_world_from_camera(
    k: FloatArray,
    world_from_camera: FloatArray,
    width_px: int = CCM_WIDTH_PX,
    height_px: int = CCM_HEIGHT_PX,
) -> CameraCalibration:
    """Build a calibration from K (3×3 px) and ``world_from_camera`` (4×4 m), as a log
    holds it: ``projection`` = K [R | t] of the inverse transform."""
    k = np.asarray(k, dtype=np.float64).reshape(3, 3)
    w = np.asarray(world_from_camera, dtype=np.float64).reshape(4, 4)
    projection = k @ invert_rigid(w)[:3, :]
    return CameraCalibration(k, w, projection, int(width_px), int(height_px))


# --------------------------------------------------------------------------
# Restricted unpickling.


def _safe_dtype(*args: Any) -> np.dtype[Any]:
    dtype: np.dtype[Any] = np.dtype(*args)
    if dtype.hasobject:
        raise pickle.UnpicklingError("object dtype refused")
    return dtype


def _safe_encode(text: str, encoding: str = "latin1") -> bytes:
    # protocol-2 pickles of bytes go through _codecs.encode(str, "latin1")
    if encoding not in ("latin1", "latin-1"):
        raise pickle.UnpicklingError(f"codec {encoding!r} refused")
    return text.encode("latin1")


def _reconstruct() -> Callable[..., Any]:
    from numpy._core.multiarray import _reconstruct as rec

    def safe(cls: Any, shape: Any, dtype_code: Any) -> Any:
        if cls is not np.ndarray:
            raise pickle.UnpicklingError(f"array class {cls!r} refused")
        return rec(cls, shape, dtype_code)

    return safe


_ALLOWED: dict[tuple[str, str], Callable[[], Any]] = {
    ("numpy.core.multiarray", "_reconstruct"): _reconstruct,
    ("numpy._core.multiarray", "_reconstruct"): _reconstruct,
    ("numpy", "ndarray"): lambda: np.ndarray,
    ("numpy", "dtype"): lambda: _safe_dtype,
    ("_codecs", "encode"): lambda: _safe_encode,
}


class _RestrictedUnpickler(pickle.Unpickler):
    """Resolves only the numpy array/dtype reconstruction functions."""

    def find_class(self, module: str, name: str) -> Any:
        factory = _ALLOWED.get((module, name))
        if factory is None:
            raise pickle.UnpicklingError(f"global {module}.{name} refused")
        return factory()


def safe_load_pickle(path: str | os.PathLike[str]) -> Any:
    """Load a pickle holding only numpy arrays and plain containers (latin1 strings).

    Raises :class:`InputError` naming the file when it references any other
    global (nothing from it runs), is truncated, or is not a pickle.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read calibration ({exc.strerror})") from None
    try:
        return _RestrictedUnpickler(io.BytesIO(data), encoding="latin1").load()
    except pickle.UnpicklingError as exc:
        raise InputError(
            f"{path}: refused: the pickle is not plain numpy data ({exc}); "
            "use a trusted CCM calibration or its JSON twin"
        ) from None
    except (EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError) as exc:
        raise InputError(f"{path}: not a readable calibration pickle ({exc})") from None


def _from_ccm(obj: Any, path: Path, stream: str) -> CameraCalibration:
    if isinstance(obj, list | tuple) and len(obj) >= 2 and obj[1] is None:
        raise InputError(
            f"{path}: this camera has no board extrinsics (CCM's moving view 4?); "
            "use a fixed view's calibration"
        )
    try:
        k = np.asarray(obj[0][stream], dtype=np.float64)
        ext = obj[1][stream]
        r = np.asarray(ext["rvec"], dtype=np.float64)
        t = np.asarray(ext["tvec"], dtype=np.float64)
        if k.shape != (3, 3) or r.shape != (3, 3) or t.size != 3:
            raise ValueError(f"shapes K {k.shape}, R {r.shape}, t {t.shape}")
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise InputError(
            f"{path}: not a CCM calibration (expected [intrinsics, extrinsics] with "
            f"'{stream}' K, rvec, tvec: {exc})"
        ) from None
    check_finite(path, stream, k, r, t)
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-4):
        raise InputError(f"{path}: extrinsic rotation of '{stream}' is not orthonormal")
    return from_extrinsics(k, r, t)


def check_finite(path: Path, stream: str, k: FloatArray, r: FloatArray, t: FloatArray) -> None:
    """:class:`InputError` (one line) when an intrinsic or extrinsic number is NaN/inf."""
    for name, arr in (("intrinsics K", k), ("extrinsic rotation", r),
                      ("extrinsic translation", t)):
        if not np.isfinite(arr).all():
            raise InputError(f"{path}: non-finite {name} of '{stream}' (NaN or inf); "
                             "the calibration is broken: use the recording's original file")


def _from_json(path: Path) -> CameraCalibration:
    try:
        doc = json.loads(path.read_text())
        k = np.asarray(doc["k"], dtype=np.float64)
        if "rotation" in doc:
            r = np.asarray(doc["rotation"], dtype=np.float64)
            t = np.asarray(doc["translation_m"], dtype=np.float64)
            check_finite(path, "json", k, r, t)
            cal = from_extrinsics(k, r, t)
        else:
            w = np.asarray(doc["world_from_camera"], dtype=np.float64)
            check_finite(path, "json", k, w[:3, :3], w[:3, 3])
            cfw = invert_rigid(w)
            cal = from_extrinsics(k, cfw[:3, :3], cfw[:3, 3])
        width = int(doc.get("width_px", CCM_WIDTH_PX))
        height = int(doc.get("height_px", CCM_HEIGHT_PX))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: not a calibration JSON ({exc})") from None
    return dataclasses.replace(cal, width_px=width, height_px=height)


def load_calibration(path: str | os.PathLike[str], stream: str = "rgb") -> CameraCalibration:
    """Read one camera's calibration from a CCM pickle (safely) or a JSON twin.

    ``stream`` picks the sensor of a CCM pickle (``rgb``, ``ir1``, ``ir2``).
    Raises :class:`InputError` naming the file for anything unreadable or unsafe.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: calibration file not found")
    if path.suffix.lower() == ".json":
        return _from_json(path)
    return _from_ccm(safe_load_pickle(path), path, stream)


def write_ccm_pickle(
    path: str | os.PathLike[str], k: FloatArray, rotation: FloatArray, translation_m: FloatArray
) -> Path:
    """Write a CCM-style calibration pickle (board → camera R, t in m) atomically.

    The same K/extrinsics are stored for ``rgb``, ``ir1`` and ``ir2``; readable
    by :func:`load_calibration` and by a plain ``pickle.load(encoding="latin1")``.
    """
    cal = from_extrinsics(k, rotation, translation_m)
    cfw = cal.camera_from_world
    ext = {
        "rvec": cfw[:3, :3].copy(),
        "tvec": cfw[:3, 3].reshape(3, 1).copy(),
        "projMatrix": cal.projection.copy(),
    }
    streams = ("rgb", "ir1", "ir2")
    obj = [{s: cal.k.copy() for s in streams}, {s: dict(ext) for s in streams}]
    path = Path(path)
    atomic_write_bytes(path, pickle.dumps(obj, protocol=4))
    return path


def write_calibration_json(path: str | os.PathLike[str], cal: CameraCalibration) -> Path:
    """Write the JSON twin of a calibration (K, board → camera R, t, size) atomically."""
    cfw = cal.camera_from_world
    doc = {
        "format": JSON_FORMAT,
        "k": cal.k.tolist(),
        "rotation": cfw[:3, :3].tolist(),
        "translation_m": cfw[:3, 3].tolist(),
        "world_from_camera": np.asarray(cal.world_from_camera).tolist(),
        "projection": cal.projection.tolist(),
        "width_px": int(cal.width_px),
        "height_px": int(cal.height_px),
    }
    path = Path(path)
    atomic_write_bytes(path, (json.dumps(doc, indent=1) + "\n").encode())
    return path
