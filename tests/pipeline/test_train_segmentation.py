"""The segmentation training script on a real recording: deterministic, and it learns."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.training.train_segmentation import (
    add_arguments,
    downscale_labels,
    soft_dice_loss,
    train,
)

REPO = Path(__file__).resolve().parents[2]


def _args(out: Path, steps: int):  # type: ignore[no-untyped-def]
    import argparse

    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(["--out", str(out), "--recordings", str(REPO / "recordings" / "demo"),
                         "--synth-scenes", "0", "--dr-scenes", "0", "--val-synth-scenes", "0",
                         "--every", "10",
                         "--steps", str(steps), "--batch", "4", "--patch", "48", "64",
                         "--no-progress"])  # fmt: skip


def test_training_is_deterministic_and_writes_weights_metrics_and_curves(tmp_path: Path) -> None:
    from perception.segmentation import ContainerSegmenter

    a = train(_args(tmp_path / "a" / "seg.pt", 30))
    b = train(_args(tmp_path / "b" / "seg.pt", 30))
    assert (tmp_path / "a" / "seg.pt").read_bytes() == (tmp_path / "b" / "seg.pt").read_bytes()
    assert a["history"] == b["history"]
    metrics = json.loads((tmp_path / "a" / "seg.metrics.json").read_text())
    assert metrics["settings"]["dice"] == 1.0 and metrics["settings"]["weight_power"] == 0.25
    assert (tmp_path / "a" / "seg.curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ContainerSegmenter.load(tmp_path / "a" / "seg.pt")  # loads like the committed weights
    assert a["history"][-1]["loss"] < a["history"][0]["loss"]


def test_soft_dice_penalises_spill_and_shortfall_alike() -> None:
    import torch

    labels = torch.zeros((1, 10, 10), dtype=torch.int64)
    labels[0, 3:7, 3:7] = 1

    def logits_for(mask: torch.Tensor) -> torch.Tensor:
        lg = torch.full((1, 3, 10, 10), -10.0)
        lg[0, 0] = 10.0
        lg[0, 0][mask] = -10.0
        lg[0, 1][mask] = 10.0
        return lg

    exact = labels[0] == 1
    spill = exact.clone()
    spill[1:3, 3:7] = True  # 8 px too many above the "rim"
    short = exact.clone()
    short[3:5, 3:7] = False  # 8 px too few
    d_exact = float(soft_dice_loss(logits_for(exact), labels))
    d_spill = float(soft_dice_loss(logits_for(spill), labels))
    d_short = float(soft_dice_loss(logits_for(short), labels))
    assert d_exact < 0.51  # the container term is ~0; the absent jug class gives ~0.5 at most
    assert d_spill > d_exact and d_short > d_exact


def test_downscale_labels_keeps_thin_parts() -> None:
    lab = np.zeros((8, 8), np.uint8)
    lab[:, 3] = 1  # a 1-px stem at full resolution covers a quarter of each 2x2 block
    small = downscale_labels(lab, 2)
    assert (small[:, 1] == 1).all() and small.sum() == 4
