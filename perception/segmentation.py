"""Container candidates detected on the pixels of a BGR frame (no ground truth).

A small fully-convolutional network (:class:`SegNet`, torch, CPU) labels every
pixel of the frame, downscaled to about 320 px wide (:func:`scale_for`:
1280×720 → 320×180, 640×360 → 320×180), as
background, *container* or *jug*; it is trained by our own script
(:mod:`pipeline.training.train_segmentation`) on synthetic renders and its weights
are committed in ``perception/models/segmentation.pt``.

Candidates are the connected components of the *object* map (container or
jug probability above one half): like a class-agnostic detector of
container-like objects, the jug is a candidate too, and a jug passing in
front of the container merges with it — which is how the tracker can lock
onto the jug, as real trackers do. Each candidate carries its
container-likeness ``score`` (mean container probability over its pixels).

>>> seg = ContainerSegmenter.load_default()                 # doctest: +SKIP
>>> result = seg.segment(frame_bgr)                         # doctest: +SKIP
>>> best = max(result.candidates, key=lambda c: c.score)    # doctest: +SKIP
>>> best.box_px, best.mask().shape                          # doctest: +SKIP
(array([612., 300., 671., 390.]), (720, 1280))
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from perception.weights import load_weights, weights_bytes

SCALE = 4
"""Reduction of a 1280×720 frame (CCM size) for the network; masks are upsampled on request."""
WORK_WIDTH_PX = 320
"""Frames are segmented at about this width: the reduction is ``round(width / 320)``
(4 for 1280×720, 2 for the 640×360 sample recordings), so the network always sees
objects at the size it was trained on."""


def scale_for(width_px: int) -> int:
    """Integer reduction that brings a frame of ``width_px`` to about :data:`WORK_WIDTH_PX`."""
    return max(1, int(round(width_px / WORK_WIDTH_PX)))
CLASSES: tuple[str, ...] = ("background", "container", "jug")
DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "models" / "segmentation.pt"
REAL_FOOTAGE_WEIGHTS = DEFAULT_WEIGHTS.with_name("segmentation_mixed2.pt")
"""The segmenter for real footage: trained on renders and domain-randomised renders (the
best measured on real CCM frames, benchmarks/README.md "Fourth round"); the renders-only
:data:`DEFAULT_WEIGHTS` stay the choice on our own renders, whose volumes they measure
better."""
TABLETOP_WEIGHTS = DEFAULT_WEIGHTS.with_name("segmentation_tabletop.pt")
"""The segmenter for real images of containers on a table with nobody in view (trained
with procedural solids of revolution; in scenes with people it takes the person:
benchmarks/README.md "The tabletop weights")."""


def scene_weights(person_in_view: bool) -> Path:
    """The segmenter weights for one real scene: :data:`REAL_FOOTAGE_WEIGHTS` where a person
    is in view (a hand was found), :data:`TABLETOP_WEIGHTS` where nobody is."""
    return REAL_FOOTAGE_WEIGHTS if person_in_view else TABLETOP_WEIGHTS


FORMAT = "handover.segmentation/1"
MIN_AREA_LOWRES_PX = 6
"""Components smaller than this (at 1/SCALE) are noise, not candidates."""


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One container-like object in a frame.

    ``box_px``: x0, y0, x1, y1 in full-resolution pixels (exclusive max);
    ``mask_lowres``: bool (h, w) at 1/``scale`` of the frame; ``area_px``:
    area in full-resolution pixels; ``score``: mean container probability
    over the mask (0..1); ``jug_score``: mean jug probability.
    """

    box_px: NDArray[np.float64]
    mask_lowres: NDArray[np.bool_]
    scale: int
    area_px: float
    score: float
    jug_score: float

    @property
    def centre_px(self) -> NDArray[np.float64]:
        """Box centre (x, y), full-resolution px."""
        b = self.box_px
        return np.array([(b[0] + b[2]) / 2, (b[1] + b[3]) / 2])

    def mask(self, shape: tuple[int, int] | None = None) -> NDArray[np.bool_]:
        """The mask at full resolution (H, W) (default: low-res size × scale)."""
        return upsample_mask(self.mask_lowres, self.scale, shape)


@dataclasses.dataclass(frozen=True)
class Segmentation:
    """Per-pixel probabilities (3, h, w) float32 at 1/``scale`` and the candidates."""

    probs: NDArray[np.float32]
    scale: int
    frame_shape: tuple[int, int]
    candidates: tuple[Candidate, ...]

    @property
    def object_prob(self) -> NDArray[np.float32]:
        """Probability of container or jug (h, w)."""
        return np.asarray(self.probs[1] + self.probs[2], np.float32)


def upsample_mask(mask_lowres: NDArray[np.bool_], scale: int,
                  shape: tuple[int, int] | None = None) -> NDArray[np.bool_]:
    """Nearest-neighbour upsampling of a low-res mask to (H, W) (cropped or padded)."""
    big = np.repeat(np.repeat(mask_lowres, scale, axis=0), scale, axis=1)
    if shape is None or big.shape == tuple(shape):
        return big
    out = np.zeros(shape, bool)
    h, w = min(shape[0], big.shape[0]), min(shape[1], big.shape[1])
    out[:h, :w] = big[:h, :w]
    return out


def box_of_mask(mask: NDArray[np.bool_], scale: int = 1) -> NDArray[np.float64]:
    """x0, y0, x1, y1 (exclusive) of a mask, times ``scale``; NaN×4 when empty."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return np.full(4, np.nan)
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float64) * scale


def _block(c_in: int, c_out: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=dilation, dilation=dilation,
                  bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class SegNet(nn.Module):
    """Tiny encoder-decoder: 1/2 (16 ch), 1/4 (32 ch), 1/8 (48 ch, dilated context) of
    the low-res input, decoded with skips and 1×1 convolutions back to 1/2; logits
    (N, 3, h/2, w/2). ~0.14 G multiply-adds per 320×180 frame."""

    def __init__(self) -> None:
        super().__init__()
        self.enc1 = _block(3, 16, 2)
        self.enc2 = nn.Sequential(_block(16, 32, 2), _block(32, 32))
        self.enc3 = nn.Sequential(_block(32, 48, 2), _block(48, 48, dilation=2),
                                  _block(48, 48, dilation=4))
        self.dec2 = nn.Sequential(nn.Conv2d(48 + 32, 32, 1, bias=False), nn.BatchNorm2d(32),
                                  nn.ReLU(inplace=True))
        self.dec1 = nn.Sequential(
            nn.Conv2d(32 + 16, 24, 1, bias=False), nn.BatchNorm2d(24), nn.ReLU(inplace=True),
            nn.Conv2d(24, 24, 3, padding=1, groups=24, bias=False),  # depthwise refinement
            nn.Conv2d(24, 16, 1, bias=False), nn.BatchNorm2d(16), nn.ReLU(inplace=True))
        self.head = nn.Conv2d(16, len(CLASSES), 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits at half the input size for a float batch (N, 3, h, w) in [0, 1]."""
        e1 = self.enc1(x)
        e2 = self.enc2(e1)
        e3 = self.enc3(e2)
        up = nn.functional.interpolate(e3, size=e2.shape[2:], mode="nearest")
        d2 = self.dec2(torch.cat([up, e2], 1))
        up = nn.functional.interpolate(d2, size=e1.shape[2:], mode="nearest")
        logits: torch.Tensor = self.head(self.dec1(torch.cat([up, e1], 1)))
        return logits


def downscale(frame_bgr: NDArray[np.uint8], scale: int = SCALE) -> NDArray[np.uint8]:
    """Frame reduced by ``scale`` (area interpolation), uint8 BGR."""
    h, w = frame_bgr.shape[:2]
    return np.asarray(cv2.resize(frame_bgr, (w // scale, h // scale),
                                 interpolation=cv2.INTER_AREA), np.uint8)


def frames_to_tensor(small_bgr: Sequence[NDArray[np.uint8]]) -> torch.Tensor:
    """Low-res frames of one size -> float tensor (N, 3, h, w) in [0, 1]."""
    arr = np.stack([np.asarray(f, np.uint8) for f in small_bgr])
    return torch.from_numpy(arr).permute(0, 3, 1, 2).float().div_(255.0)


def candidates_from_probs(probs: NDArray[np.float32], scale: int,
                          threshold: float = 0.5) -> tuple[Candidate, ...]:
    """Connected components (8-connected) of the object map (container+jug probability
    above ``threshold``) of at least :data:`MIN_AREA_LOWRES_PX` pixels, as candidates
    sorted by decreasing score. No morphological opening: at 1/4 resolution a
    glass stem is 1–2 px wide. Pure function."""
    obj = ((probs[1] + probs[2]) > threshold).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(obj, connectivity=8)
    out = []
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] < MIN_AREA_LOWRES_PX:
            continue
        x, y, w, h = (int(v) for v in stats[k, :4])
        # within the component's box only (the same pixels in the same order as on the
        # whole map, so the same means bit for bit: the cost is the object's, not the frame's)
        box = (slice(y, y + h), slice(x, x + w))
        sub = labels[box] == k
        m = np.zeros(labels.shape, bool)
        m[box] = sub
        out.append(Candidate(
            box_px=np.array([x, y, x + w, y + h], np.float64) * scale,
            mask_lowres=m, scale=scale,
            area_px=float(stats[k, cv2.CC_STAT_AREA] * scale * scale),
            score=float(probs[1][box][sub].mean()), jug_score=float(probs[2][box][sub].mean()),
        ))
    return tuple(sorted(out, key=lambda c: (-c.score, c.box_px[0], c.box_px[1])))


class ContainerSegmenter:
    """Runs :class:`SegNet` on frames and extracts candidates. Deterministic on CPU."""

    def __init__(self, net: SegNet, meta: dict[str, Any] | None = None,
                 scale: int | None = None) -> None:
        self.net = net.eval()
        self.meta = dict(meta or {})
        self.scale = scale  # None: scale_for(frame width)

    @classmethod
    def load(cls, path: Path | str) -> ContainerSegmenter:
        """Load weights written by :meth:`save_bytes`; :class:`InputError` when unreadable."""
        net, meta = load_weights(path, FORMAT, SegNet, "segmentation",
                                 "python -m pipeline.training.train_segmentation")
        assert isinstance(net, SegNet)
        return cls(net, meta)

    @classmethod
    def load_default(cls) -> ContainerSegmenter:
        """Load the committed weights ``perception/models/segmentation.pt``."""
        return cls.load(DEFAULT_WEIGHTS)

    def save_bytes(self) -> bytes:
        """Serialised weights (float16) and metadata."""
        return weights_bytes(self.net, FORMAT, {**self.meta, "work_width_px": WORK_WIDTH_PX})

    def scale_of(self, frame_bgr: NDArray[np.uint8]) -> int:
        """The reduction used for this frame."""
        return self.scale or scale_for(int(frame_bgr.shape[1]))

    @torch.no_grad()
    def probabilities(self, frames_bgr: Sequence[NDArray[np.uint8]]) -> NDArray[np.float32]:
        """Class probabilities (N, 3, H/scale, W/scale) of frames of one size."""
        scale = self.scale_of(frames_bgr[0])
        small = [downscale(f, scale) for f in frames_bgr]
        x = frames_to_tensor(small)
        logits = self.net(x)
        logits = nn.functional.interpolate(logits, size=x.shape[2:], mode="bilinear",
                                           align_corners=False)
        return np.asarray(torch.softmax(logits, dim=1).numpy(), np.float32)

    def segment_batch(self, frames_bgr: Sequence[NDArray[np.uint8]]) -> list[Segmentation]:
        """Segment frames of one size in one forward pass (e.g. both views of a pair)."""
        if not frames_bgr:
            return []
        probs = self.probabilities(frames_bgr)
        shape = frames_bgr[0].shape[:2]
        scale = self.scale_of(frames_bgr[0])
        return [Segmentation(p, scale, (int(shape[0]), int(shape[1])),
                             candidates_from_probs(p, scale)) for p in probs]

    def segment(self, frame_bgr: NDArray[np.uint8]) -> Segmentation:
        """Segment one BGR frame."""
        return self.segment_batch([frame_bgr])[0]


def detect_candidates(frame_bgr: NDArray[np.uint8],
                      segmenter: ContainerSegmenter | None = None) -> tuple[Candidate, ...]:
    """Container candidates of one frame (loads the default segmenter when none given)."""
    seg = segmenter or ContainerSegmenter.load_default()
    return seg.segment(frame_bgr).candidates
