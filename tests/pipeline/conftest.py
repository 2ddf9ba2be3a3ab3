"""The tiny stereo recording of the perception tests, for the pipeline's runs; a dataset
root holding several of the committed sample recordings (symlinked) for the batches."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.perception.conftest import tiny_recording  # noqa: F401

REPO = Path(__file__).resolve().parents[2]
SAMPLES = ("demo", "clear_region", "disjoint_regions", "jug_crossing", "no_region")


def make_dataset(root: Path, samples: tuple[str, ...] = SAMPLES) -> Path:
    """``root`` with the samples' container folders linked in and one annotations.csv."""
    root.mkdir(parents=True, exist_ok=True)
    header, rows = "", []
    for name in samples:
        src = REPO / "recordings" / name
        for container in sorted(src.glob("C*")):
            (root / container.name).symlink_to(container, target_is_directory=True)
        lines = (src / "annotations.csv").read_text().splitlines()
        header, rows = lines[0], rows + lines[1:]
    (root / "annotations.csv").write_text("\n".join([header, *rows]) + "\n")
    return root


def without_view(root: Path, container: str, camera: int) -> Path:
    """Replace the link of ``container`` by a copy lacking camera ``camera``'s video."""
    link = root / container
    src = link.resolve()
    link.unlink()
    shutil.copytree(src, link)
    for mp4 in (link / "rgb").glob(f"*_c{camera}.mp4"):
        mp4.unlink()
    return root


@pytest.fixture(scope="session")
def sample_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The five sample recordings under one dataset root."""
    return make_dataset(tmp_path_factory.mktemp("dataset") / "ds")
