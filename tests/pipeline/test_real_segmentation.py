"""Container segmentation on real CCM frames against the hand-drawn polygons of
benchmarks/labels/real_segmentation.json (skipped when ../shared/corsmal is absent).

The floors are below the figures of benchmarks/README.md ("Real images") with a margin;
update them only with a new measurement (benchmarks/eval_real_segmentation.py).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.evaluate_real import crop_canvas, dims_from_ratio, evaluate_image, load_labels

ROOT = Path(__file__).resolve().parents[2]
REAL = ROOT.parent / "shared" / "corsmal" / "real"
LABELS = ROOT / "benchmarks" / "labels" / "real_segmentation.json"
DR_WEIGHTS = ROOT / "perception" / "models" / "segmentation_dr.pt"
"""The domain-randomised segmenter (the default weights are trained on renders only)."""
OPAQUE_FLOOR = 0.65
TRANSPARENT_FLOOR = 0.25


def test_labels_cover_every_real_image() -> None:
    labels = load_labels(LABELS)
    frames = [x for x in labels if x.path.startswith("frames/")]
    crops = [x for x in labels if x.is_crop]
    assert len(frames) == 6 and len(crops) == 22
    for x in labels:
        if x.container is not None:
            assert x.mask("container").sum() > 1000, x.path
    assert all(x.mask("jug").any() for x in frames if x.container is not None)


def test_silhouette_dimensions_from_a_known_side() -> None:
    m = np.zeros((200, 100), bool)
    m[20:140, 30:70] = True  # 120 px high, 40 px wide
    h, w = dims_from_ratio(m, 90.0, 30.0)
    assert h == pytest.approx(90.0) and w == pytest.approx(30.0)
    canvas, (x0, y0) = crop_canvas(np.zeros((130, 60, 3), np.uint8))
    assert canvas.shape[0] == 200 and canvas.shape[1] == 356 and (x0, y0) == (148, 35)


@pytest.mark.skipif(not REAL.is_dir(), reason="../shared/corsmal/real not present")
def test_real_ccm_frames_floor() -> None:
    from perception.segmentation import ContainerSegmenter

    seg = ContainerSegmenter.load(DR_WEIGHTS)
    opaque, transparent = [], []
    for img in load_labels(LABELS):
        if img.is_crop:
            continue
        frame = cv2.imread(str(REAL / img.path), cv2.IMREAD_COLOR)
        rows, _ = evaluate_image(img, frame, seg, ("grabcut",), None)
        (row,) = rows
        assert not row["jug_taken"], img.path
        if img.container is None:
            continue
        (transparent if img.transparent else opaque).append(row["iou"])
    assert np.mean(opaque) >= OPAQUE_FLOOR, opaque
    assert np.mean(transparent) >= TRANSPARENT_FLOOR, transparent
