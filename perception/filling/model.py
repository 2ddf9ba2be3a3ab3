"""The filling classifier: a small CNN on container crops (torch, CPU).

Input: BGR crops of the container (any size), resized to ``CROP_PX`` square
after padding to a square around the box centre; output: probabilities over
the 8 classes of ``replay.schema.FILLING_CLASSES``.

>>> clf = FillingClassifier.load_default()          # doctest: +SKIP
>>> clf.predict([crop_bgr]).shape                   # doctest: +SKIP
(1, 8)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from perception.weights import load_weights, weights_bytes
from replay.schema import FILLING_CLASSES

CROP_PX = 64
"""Side of the square network input, px."""
DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "models" / "filling.pt"
FORMAT = "handover.filling/1"


def square_crop(frame_bgr: NDArray[np.uint8], box_px: Sequence[float] | NDArray[np.float64],
                margin: float = 0.15, size: int = CROP_PX) -> NDArray[np.uint8]:
    """Square crop around ``box_px`` (x0, y0, x1, y1 px) enlarged by ``margin`` per side,
    zero-padded at the image border and resized to ``size`` × ``size`` (uint8 BGR)."""
    x0, y0, x1, y1 = (float(v) for v in box_px)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    side = max(x1 - x0, y1 - y0, 4.0) * (1 + 2 * margin)
    h, w = frame_bgr.shape[:2]
    ax0, ay0 = int(round(cx - side / 2)), int(round(cy - side / 2))
    n = int(round(side))
    out = np.zeros((n, n, 3), np.uint8)
    sx0, sy0, sx1, sy1 = max(ax0, 0), max(ay0, 0), min(ax0 + n, w), min(ay0 + n, h)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - ay0 : sy1 - ay0, sx0 - ax0 : sx1 - ax0] = frame_bgr[sy0:sy1, sx0:sx1]
    return np.asarray(cv2.resize(out, (size, size), interpolation=cv2.INTER_AREA), np.uint8)


class FillingNet(nn.Module):
    """Four conv blocks (16-32-64-96 channels, BN, ReLU, 2× max-pool), global
    average pooling and a linear layer to 8 logits. ~0.1 M parameters."""

    def __init__(self, n_classes: int = len(FILLING_CLASSES)) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 3
        for c_out in (16, 32, 64, 96):
            layers += [
                nn.Conv2d(c_in, c_out, 3, padding=1, bias=False),
                nn.BatchNorm2d(c_out),
                nn.ReLU(inplace=True),
                nn.MaxPool2d(2),
            ]
            c_in = c_out
        self.features = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Dropout(0.2), nn.Linear(c_in, n_classes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits (N, 8) of a float batch (N, 3, CROP_PX, CROP_PX) in [0, 1], BGR order."""
        f = self.features(x)
        logits: torch.Tensor = self.head(f.mean(dim=(2, 3)))
        return logits


def to_tensor(crops_bgr: Sequence[NDArray[np.uint8]], size: int = CROP_PX) -> torch.Tensor:
    """Batch of crops (any size, uint8 BGR) -> float tensor (N, 3, size, size) in [0, 1]."""
    arr = np.empty((len(crops_bgr), size, size, 3), np.uint8)
    for i, crop in enumerate(crops_bgr):
        c = np.asarray(crop)
        if c.ndim != 3 or c.shape[2] != 3:
            raise ValueError(f"crop {i}: shape {c.shape}, expected (H, W, 3) BGR")
        arr[i] = c if c.shape[:2] == (size, size) else cv2.resize(
            c, (size, size), interpolation=cv2.INTER_AREA
        )
    return torch.from_numpy(arr).permute(0, 3, 1, 2).float().div_(255.0)


class FillingClassifier:
    """Inference wrapper around :class:`FillingNet` with its training metadata."""

    def __init__(self, net: FillingNet, meta: dict[str, Any] | None = None) -> None:
        self.net = net.eval()
        self.meta = dict(meta or {})

    @classmethod
    def load(cls, path: Path | str) -> FillingClassifier:
        """Load weights written by :meth:`save_bytes`; :class:`InputError` when unreadable."""
        net, meta = load_weights(path, FORMAT, FillingNet, "filling", "handover train-filling")
        assert isinstance(net, FillingNet)
        return cls(net, meta)

    @classmethod
    def load_default(cls) -> FillingClassifier:
        """Load the committed weights ``perception/models/filling.pt``."""
        return cls.load(DEFAULT_WEIGHTS)

    def save_bytes(self) -> bytes:
        """Serialised weights (float16 tensors, to stay small) plus metadata JSON."""
        return weights_bytes(self.net, FORMAT, self.meta)

    @torch.no_grad()
    def predict(self, crops_bgr: Sequence[NDArray[np.uint8]]) -> NDArray[np.float64]:
        """Class probabilities (N, 8), order ``FILLING_CLASSES``, for N uint8 BGR crops."""
        if len(crops_bgr) == 0:
            return np.zeros((0, len(FILLING_CLASSES)))
        self.net.eval()
        logits = self.net(to_tensor(crops_bgr).to(next(self.net.parameters()).dtype))
        return np.asarray(torch.softmax(logits.double(), dim=1).numpy(), np.float64)
