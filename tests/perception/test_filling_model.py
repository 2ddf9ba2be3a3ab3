"""The filling classifier: committed weights, predictions on real renders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from perception.filling.model import DEFAULT_WEIGHTS, FillingClassifier, square_crop
from replay.errors import InputError
from replay.schema import FILLING_CLASSES


@pytest.fixture(scope="module")
def held_out_crops():  # type: ignore[no-untyped-def]
    """Crops rendered by the recording generator with a seed never used in training."""
    from pipeline.training.synth_source import synth_crops

    return synth_crops(7, seed=424242, frames_per_scene=4, progress=False)


def test_committed_weights_are_small_and_load() -> None:
    assert DEFAULT_WEIGHTS.stat().st_size < 400_000
    clf = FillingClassifier.load_default()
    assert clf.meta["classes"] == list(FILLING_CLASSES)


def test_predicts_real_crops_above_chance(held_out_crops) -> None:  # type: ignore[no-untyped-def]
    clf = FillingClassifier.load_default()
    probs = clf.predict(list(held_out_crops.crops))
    assert probs.shape == (len(held_out_crops), 8)
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-6)
    acc = float((probs.argmax(1) == held_out_crops.labels).mean())
    assert len(held_out_crops) >= 30
    assert acc > 0.4, f"accuracy {acc:.2f} on {len(held_out_crops)} held-out crops (chance 0.125)"
    # deterministic
    assert np.array_equal(probs, clf.predict(list(held_out_crops.crops)))


def test_square_crop_pads_at_the_border() -> None:
    frame = np.full((100, 200, 3), 200, np.uint8)
    crop = square_crop(frame, (180, 80, 220, 120), size=32)
    assert crop.shape == (32, 32, 3)
    assert crop[0, 0].tolist() == [200, 200, 200] and crop[-1, -1].tolist() == [0, 0, 0]


def test_unreadable_weights_are_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(InputError, match="unreadable filling weights"):
        FillingClassifier.load(bad)
    with pytest.raises(InputError, match="not found"):
        FillingClassifier.load(tmp_path / "missing.pt")
