"""The MediaPipe hand model files: where they come from, where they are cached, checks.

The palm detector and the 21-landmark hand model are the MediaPipe Hands models
(Apache-2.0, Google), taken from the pinned ``mediapipe`` wheel on PyPI at install
time (``make install`` runs ``python -m perception.hand_models``): the wheel is
fetched with ``pip download --no-deps`` (mediapipe itself is never installed: it
pins protobuf < 5), only the two ``.tflite`` files are extracted, their sha256 is
checked against :data:`MODEL_FILES`, and they are written (temp file + rename) to
:func:`model_dir`. Nothing is downloaded at run time: :func:`model_path` only
checks the cached file and, when it is missing or its checksum is wrong, raises an
:class:`replay.errors.InputError` naming the file and ``make install``.

>>> sorted(MODEL_FILES)
['hand_landmark_full.tflite', 'hand_landmark_lite.tflite', 'palm_detection_full.tflite']
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from replay.errors import InputError, cli_main

MEDIAPIPE_VERSION = "0.10.18"
"""The mediapipe release the files come from (the same files ship in 0.10.14–0.10.21)."""
WHEEL_PLATFORM = "manylinux_2_17_x86_64"
WHEEL_PYTHON = "3.11"

MODEL_FILES: dict[str, tuple[str, str]] = {
    "palm_detection_full.tflite": (
        "mediapipe/modules/palm_detection/palm_detection_full.tflite",
        "1b14e9422c6ad006cde6581a46c8b90dd573c07ab7f3934b5589e7cea3f89a54",
    ),
    "hand_landmark_full.tflite": (
        "mediapipe/modules/hand_landmark/hand_landmark_full.tflite",
        "11c272b891e1a99ab034208e23937a8008388cf11ed2a9d776ed3d01d0ba00e3",
    ),
    "hand_landmark_lite.tflite": (  # the smaller landmark model (an option, not the default)
        "mediapipe/modules/hand_landmark/hand_landmark_lite.tflite",
        "048edd3645c9bf7397d19a9f6e3a42957d6e414c9bea6598030a2e9b624156e6",
    ),
}
"""File name → (path inside the wheel, sha256 of its bytes)."""

FIX = "run `make install` (or `python -m perception.hand_models`)"


def model_dir() -> Path:
    """Folder of the cached model files: ``$HANDOVER_MODEL_DIR`` if set, else
    ``~/.cache/handover/models/mediapipe-<version>``."""
    env = os.environ.get("HANDOVER_MODEL_DIR")
    if env:
        return Path(env)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "handover" / "models" / f"mediapipe-{MEDIAPIPE_VERSION}"


def sha256_file(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def model_path(name: str, folder: Path | None = None) -> Path:
    """The verified path of model file ``name`` (a key of :data:`MODEL_FILES`).

    Raises :class:`InputError` (one line: the file, the problem, ``make install``) when
    the file is missing or its sha256 is not the pinned one.
    """
    _, want = MODEL_FILES[name]
    path = (folder or model_dir()) / name
    if not path.is_file():
        raise InputError(f"{path}: hand model file missing; {FIX}")
    got = sha256_file(path)
    if got != want:
        raise InputError(
            f"{path}: hand model file has the wrong sha256 ({got[:12]}…, expected "
            f"{want[:12]}…); {FIX}"
        )
    return path


def models_present(folder: Path | None = None) -> bool:
    """True when every model file is cached with the right checksum."""
    try:
        for name in MODEL_FILES:
            model_path(name, folder)
    except InputError:
        return False
    return True


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def extract_models(wheel: Path, folder: Path) -> list[Path]:
    """Extract the model files from a mediapipe wheel into ``folder``, checking sha256.

    Raises :class:`InputError` when the wheel is missing or no zip, lacks a file or a
    checksum differs.
    """
    out = []
    try:
        z = zipfile.ZipFile(wheel)
    except (OSError, zipfile.BadZipFile) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise InputError(f"{wheel}: cannot read the wheel ({reason}); give the mediapipe "
                         f"{MEDIAPIPE_VERSION} wheel, or leave --wheel out to fetch it") from None
    with z:
        names = set(z.namelist())
        for name, (inner, want) in MODEL_FILES.items():
            if inner not in names:
                raise InputError(f"{wheel}: has no {inner}")
            data = z.read(inner)
            got = hashlib.sha256(data).hexdigest()
            if got != want:
                raise InputError(f"{wheel}: {inner} has sha256 {got}, expected {want}")
            _atomic_write(folder / name, data)
            out.append(folder / name)
    return out


def download_wheel(dest: Path) -> Path:
    """``pip download --no-deps mediapipe==<version>`` (the cp311 manylinux x86_64 wheel)
    into ``dest``; returns the wheel path."""
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--quiet",
           f"mediapipe=={MEDIAPIPE_VERSION}", "--only-binary=:all:",
           "--python-version", WHEEL_PYTHON, "--implementation", "cp",
           "--platform", WHEEL_PLATFORM, "-d", str(dest)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True)
    wheels = sorted(dest.glob(f"mediapipe-{MEDIAPIPE_VERSION}-*.whl"))
    if done.returncode != 0 or not wheels:
        last = (done.stderr.strip().splitlines() or ["no wheel"])[-1]
        raise InputError(f"pip download mediapipe=={MEDIAPIPE_VERSION} failed: {last}")
    return wheels[0]


def ensure_models(folder: Path | None = None, wheel: Path | None = None) -> Path:
    """Make sure the model files are cached in ``folder`` (default :func:`model_dir`),
    from ``wheel`` or a ``pip download`` of the pinned release; returns the folder."""
    target = folder or model_dir()
    if models_present(target):
        return target
    if wheel is not None:
        extract_models(wheel, target)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            extract_models(download_wheel(Path(tmp)), target)
    return target


@cli_main
def main(argv: list[str] | None = None) -> int:
    """``python -m perception.hand_models [--dir DIR] [--wheel WHL]``: fetch and verify."""
    ap = argparse.ArgumentParser(description="fetch the MediaPipe hand models (install time)")
    ap.add_argument("--dir", type=Path, default=None, help="cache folder (default: ~/.cache/...)")
    ap.add_argument("--wheel", type=Path, default=None, help="a local mediapipe wheel")
    args = ap.parse_args(argv)
    folder = ensure_models(args.dir, args.wheel)
    print(f"hand models (mediapipe {MEDIAPIPE_VERSION}, Apache-2.0, sha256 verified): {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
