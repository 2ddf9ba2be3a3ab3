"""Training crops for the filling classifier, from our own synthetic renders.

Two sources, both labelled with ``replay.schema.FILLING_CLASSES`` indices
(opaque containers C1/C2 are *unknown* whatever they hold, since the content
cannot be seen; transparent ones are labelled with their filling):

- :func:`render_crops` — our small PyBullet scene (:mod:`pipeline.training.render`),
  random container, filling, pose, camera and light, cropped around the
  container's rendered mask exactly like inference crops the tracked box
  (:func:`perception.filling.model.square_crop`);
- :func:`recording_crops` — frames of synthetic CCM-style recordings (written
  by ``handover synth``), cropped around the ground-truth container mask, the
  label from the recording's annotation.

Deterministic for a seed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import cast

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from perception.filling.model import CROP_PX, square_crop
from replay.containers import CONTAINERS, FEASIBLE_FILLINGS, filling_class
from replay.schema import FILLING_CLASSES

TRANSPARENT_IDS = tuple(c.id for c in CONTAINERS.values() if c.transparent)
OPAQUE_IDS = tuple(c.id for c in CONTAINERS.values() if not c.transparent)


@dataclasses.dataclass(frozen=True)
class CropSet:
    """Crops (N, CROP_PX, CROP_PX, 3) uint8 BGR, labels (N,) int64, container ids (N,)."""

    crops: NDArray[np.uint8]
    labels: NDArray[np.int64]
    container_ids: NDArray[np.str_]

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    @staticmethod
    def concat(parts: list[CropSet]) -> CropSet:
        """Concatenate crop sets."""
        return CropSet(np.concatenate([p.crops for p in parts]),
                       np.concatenate([p.labels for p in parts]),
                       np.concatenate([p.container_ids for p in parts]))


def label_of(container_id: str, filling_type: str, level: float) -> int:
    """Class index: *unknown* for opaque containers, else the filling class."""
    if not CONTAINERS[container_id].transparent:
        return FILLING_CLASSES.index("unknown")
    return FILLING_CLASSES.index(filling_class(filling_type, level))


def box_of(mask: NDArray[np.bool_]) -> tuple[float, float, float, float] | None:
    """Bounding box x0, y0, x1, y1 (px, exclusive max) of a mask; None when empty."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return None
    return float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)


def jitter_box(box: tuple[float, float, float, float], rng: np.random.Generator,
               amount: float = 0.08) -> tuple[float, float, float, float]:
    """Shift and scale a box by up to ``amount`` of its size (tracker-like box noise)."""
    x0, y0, x1, y1 = box
    w, h = x1 - x0, y1 - y0
    d = rng.uniform(-amount, amount, 4) * np.array([w, h, w, h])
    return x0 + d[0], y0 + d[1], x1 + d[2], y1 + d[3]


def _plan(n: int, rng: np.random.Generator,
          containers: tuple[str, ...]) -> Iterator[tuple[str, str, float]]:
    """Balanced class plan: 1/8 opaque (unknown), 7/8 transparent spread over fillings."""
    transparent = [c for c in containers if c in TRANSPARENT_IDS]
    opaque = [c for c in containers if c in OPAQUE_IDS]
    for i in range(n):
        k = i % 8
        if k == 7 and opaque or not transparent:
            ftype, level = FEASIBLE_FILLINGS[int(rng.integers(len(FEASIBLE_FILLINGS)))]
            yield opaque[int(rng.integers(len(opaque)))], ftype, level
        else:
            ftype, level = FEASIBLE_FILLINGS[k % 7]
            yield transparent[int(rng.integers(len(transparent)))], ftype, level


def render_crops(n: int, seed: int, containers: tuple[str, ...] = tuple(CONTAINERS),
                 render_px: int = 112, progress: bool = True) -> CropSet:
    """``n`` crops from our PyBullet scene, deterministic for ``seed``."""
    from pipeline.training.render import SEG_CONTAINER, MiniScene, SceneParams

    rng = np.random.default_rng(seed)
    crops = np.zeros((n, CROP_PX, CROP_PX, 3), np.uint8)
    labels = np.zeros(n, np.int64)
    ids = []
    with MiniScene(seed) as scene:
        plan = list(_plan(n, rng, containers))
        for i, (cid, ftype, level) in enumerate(tqdm(plan, desc="render crops", disable=not
                                                     progress, leave=False)):
            img, lab = scene.render(SceneParams(cid, ftype, level), rng, render_px, render_px)
            box = box_of(lab == SEG_CONTAINER) or (0.0, 0.0, render_px, render_px)
            crops[i] = square_crop(img, jitter_box(box, rng))
            labels[i] = label_of(cid, ftype, level)
            ids.append(cid)
    return CropSet(crops, labels, np.array(ids))


def read_video_bgr(path: Path) -> Iterator[NDArray[np.uint8]]:
    """Decode an mp4 (PyAV) frame by frame as BGR uint8 arrays."""
    import av

    with av.open(str(path)) as container:
        for frame in container.decode(video=0):
            # PyAV types to_ndarray for every format; bgr24 is uint8
            yield cast(NDArray[np.uint8], frame.to_ndarray(format="bgr24"))


def recording_crops(root: Path, every: int = 3, seed: int = 0, progress: bool = True,
                    min_area_px: int = 150) -> CropSet:
    """Crops around the ground-truth container masks of every synthetic recording under
    ``root`` (both views, every ``every``-th frame, masks of at least ``min_area_px``)."""
    from replay.containers import parse_ccm_name
    from replay.dataset import GroundTruth, list_recordings

    rng = np.random.default_rng(seed)
    crops, labels, ids = [], [], []
    recs = list_recordings(Path(root))
    for rec in tqdm(recs, desc="recording crops", disable=not progress, leave=False):
        if not rec.ground_truth.exists():
            continue
        gt = GroundTruth.load(rec.ground_truth)
        name = parse_ccm_name(rec.stem)
        label = label_of(rec.container_id, name.filling_type, name.filling_level)
        for v, cam in enumerate((1, 2)):
            for f, frame in enumerate(read_video_bgr(rec.video(cam))):
                if f % every or f >= gt.n_frames:
                    continue
                mask = gt.container_masks[f, v]
                if mask.sum() < min_area_px:
                    continue
                box = box_of(mask)
                assert box is not None
                crops.append(square_crop(frame, jitter_box(box, rng)))
                labels.append(label)
                ids.append(rec.container_id)
    if not crops:
        return CropSet(np.zeros((0, CROP_PX, CROP_PX, 3), np.uint8), np.zeros(0, np.int64),
                       np.array([], dtype=str))
    return CropSet(np.stack(crops), np.array(labels, np.int64), np.array(ids))
