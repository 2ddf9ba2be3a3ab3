"""Filling type × level classification (CNN per frame and view) and its fusion.

- :mod:`perception.filling.fusion` — pure fusion across views and time
  (``fuse``, ``fuse_sequence``, ``recording_probs``, ``TRANSITION``, ``INITIAL``);
  no torch.
- :mod:`perception.filling.model` — ``FillingClassifier`` (torch, CPU):
  ``FillingClassifier.load_default().predict(crops_bgr) -> (N, 8)``.
- :mod:`pipeline.training.filling_dataset` — training crops from the synthetic renderer.
- :mod:`pipeline.training.train_filling` — ``main(argv)``, the reproducible training
  script behind ``handover train-filling``.

``FillingClassifier`` is imported lazily so that importing this package does
not import torch.
"""

from __future__ import annotations

from typing import Any

from perception.filling.fusion import (
    INITIAL,
    TRANSITION,
    decision,
    fuse,
    fuse_sequence,
    recording_probs,
)

__all__ = [
    "INITIAL", "TRANSITION", "FillingClassifier", "decision", "fuse", "fuse_sequence",
    "recording_probs",
]  # fmt: skip


def __getattr__(name: str) -> Any:
    if name == "FillingClassifier":
        from perception.filling.model import FillingClassifier

        return FillingClassifier
    raise AttributeError(name)
