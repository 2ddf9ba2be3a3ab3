"""Training the filling classifier: deterministic crops, reproducible training, reports."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from perception.filling.model import FillingClassifier
from pipeline.training.train_filling import main as train_main
from replay.schema import FILLING_CLASSES


def test_rendered_crops_are_deterministic() -> None:
    from pipeline.training.filling_dataset import render_crops

    a = render_crops(4, seed=5, progress=False)
    b = render_crops(4, seed=5, progress=False)
    assert np.array_equal(a.crops, b.crops) and np.array_equal(a.labels, b.labels)
    assert not np.array_equal(a.crops, render_crops(4, seed=6, progress=False).crops)


def test_training_is_reproducible_and_writes_its_reports(tmp_path: Path) -> None:
    # the data set is rendered once (cached), training runs twice
    args = ["--n-train", "24", "--synth-scenes", "0", "--val-synth-scenes", "0",
            "--n-val", "8", "--epochs", "1", "--batch", "8", "--threads", "1",
            "--no-progress", "--cache", str(tmp_path / "cache")]  # fmt: skip
    assert train_main([*args, "--out", str(tmp_path / "a.pt")]) == 0
    assert train_main([*args, "--out", str(tmp_path / "b.pt")]) == 0
    a = FillingClassifier.load(tmp_path / "a.pt").net.state_dict()
    b = FillingClassifier.load(tmp_path / "b.pt").net.state_dict()
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    metrics = json.loads((tmp_path / "a.metrics.json").read_text())
    assert metrics["n_train"] == 24 and len(metrics["history"]) == 1
    assert np.array(metrics["val"]["confusion"]).sum() == 8
    assert (tmp_path / "a.confusion.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob("*.tmp"))


def test_bad_training_arguments_exit_2(tmp_path: Path) -> None:
    assert (
        train_main(
            [
                "--out",
                str(tmp_path / "x.pt"),
                "--n-train",
                "2",
                "--synth-scenes",
                "0",
                "--no-progress",
            ]
        )
        == 2
    )


def test_frame_labels_follow_the_current_level() -> None:
    from pipeline.training.synth_source import frame_label

    idx = FILLING_CLASSES.index
    assert frame_label("C3", "water", 0.0) == idx("empty")
    assert frame_label("C3", "water", 0.45) == idx("water50")
    assert frame_label("C3", "water", 0.25) is None  # mid-pour: skipped
    assert frame_label("C5", "rice", 0.88) == idx("rice90")
    assert frame_label("C1", "rice", 0.9) == idx("unknown")  # opaque: content unseen
    assert frame_label("C2", "none", 0.0) == idx("unknown")
