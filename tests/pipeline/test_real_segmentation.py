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

from perception.frame_masks import crop_canvas
from perception.hand_models import models_present
from pipeline.evaluate_real import (
    dimension_scores,
    dims_from_ratio,
    evaluate_image,
    load_labels,
    read_dimensions,
)

ROOT = Path(__file__).resolve().parents[2]
REAL = ROOT.parent / "shared" / "corsmal" / "real"
LABELS = ROOT / "benchmarks" / "labels" / "real_segmentation.json"
WEIGHTS = ROOT / "perception" / "models" / "segmentation_mixed.pt"
"""The segmenter trained on renders and domain-randomised renders (issue #11)."""
OPAQUE_FLOOR = 0.70  # measured 0.76 (network alone) / 0.79 (with the grip cue), session 4
TRANSPARENT_FLOOR = 0.40  # measured 0.48 / 0.56
HANDS_OPAQUE_FLOOR = 0.72
HANDS_TRANSPARENT_FLOOR = 0.50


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
def test_where_the_single_view_allows_the_dimension_target() -> None:
    """On the hand-drawn label masks themselves: the silhouette's ratio is within 10 % of
    the known height and width for about half the 25 images (the camera looks down on
    the rims); as a solid of revolution (upright, the rim's top arc giving the elevation)
    for nearly all of them (benchmarks/README.md, "Fourth round")."""
    dims = read_dimensions(REAL / "containers" / "dimensions.csv")
    ratio = solid = 0
    for img in load_labels(LABELS):
        d = (119.0, 98.0) if img.container == "C1" else (
            dims.get(int(img.path.split("_")[1].split(".")[0])) if img.is_crop else None)
        if d is None:
            continue
        cont = img.mask("container")
        row = dimension_scores(cont, cont, d)
        assert row["added_h_pct"] == pytest.approx(0.0)  # the label adds nothing to itself
        ratio += row["allows"]
        solid += row["solid_allows"]
    assert ratio <= 14 and solid >= 20, (ratio, solid)  # measured 13 and 22 of 25


def _ccm_ious(seg: object, hands: bool, method: str = "grabcut", classifier: object = None
              ) -> tuple[list[float], list[float]]:
    """Container IoU (``method`` refinement) of the opaque and the transparent CCM frames;
    with ``hands``, the real hand detector's keypoints go to the tracker and the grip cue.
    Asserts that the jug is never taken for the container."""
    models = None
    if hands:
        from perception.mediapipe_hands import HandModels

        models = HandModels()
    opaque, transparent = [], []
    for img in load_labels(LABELS):
        if img.is_crop:
            continue
        frame = cv2.imread(str(REAL / img.path), cv2.IMREAD_COLOR)
        kp = None
        if models is not None:
            from perception.mediapipe_hands import hands_in_image

            kp = hands_in_image(models, frame)
        rows, _ = evaluate_image(img, frame, seg, (method,), None, kp,
                                 frozenset({"hands"}) if hands else frozenset(), classifier)
        (row,) = rows
        assert not row["jug_taken"], img.path
        if img.container is None:
            continue
        (transparent if img.transparent else opaque).append(row["iou"])
    return opaque, transparent


@pytest.mark.skipif(not REAL.is_dir(), reason="../shared/corsmal/real not present")
def test_real_ccm_frames_floor() -> None:
    """The network alone (no hands), GrabCut refinement."""
    from perception.segmentation import ContainerSegmenter

    opaque, transparent = _ccm_ious(ContainerSegmenter.load(WEIGHTS), hands=False)
    assert np.mean(opaque) >= OPAQUE_FLOOR, opaque
    assert np.mean(transparent) >= TRANSPARENT_FLOOR, transparent


@pytest.mark.skipif(not REAL.is_dir() or not models_present(),
                    reason="../shared/corsmal/real or the hand model files absent")
def test_real_ccm_frames_with_the_grip_cue_floor() -> None:
    """With the real hand detector and the grip cue (perception.cues): the held clear cup
    is found (it is not without hands) and the jug is still never taken."""
    from perception.segmentation import ContainerSegmenter

    opaque, transparent = _ccm_ious(ContainerSegmenter.load(WEIGHTS), hands=True)
    assert np.mean(opaque) >= HANDS_OPAQUE_FLOOR, opaque
    assert np.mean(transparent) >= HANDS_TRANSPARENT_FLOOR, transparent


MIXED2 = ROOT / "perception" / "models" / "segmentation_mixed2.pt"
AUTO_OPAQUE_FLOOR = 0.78  # measured 0.83 (benchmarks/README.md, "Fourth round")
AUTO_TRANSPARENT_FLOOR = 0.60  # measured 0.65: the target


@pytest.mark.skipif(not REAL.is_dir() or not models_present(),
                    reason="../shared/corsmal/real or the hand model files absent")
def test_real_ccm_frames_auto_refinement_floor() -> None:
    """segmentation_mixed2.pt, real hands, ``auto`` refinement (GrabCut with the hands'
    bones as probable background for what the filling classifier calls opaque, completed
    as a solid of revolution otherwise): the transparent target of issue #11 is held."""
    from perception.filling.model import FillingClassifier
    from perception.segmentation import ContainerSegmenter

    opaque, transparent = _ccm_ious(ContainerSegmenter.load(MIXED2), True, "auto",
                                    FillingClassifier.load_default())
    assert np.mean(opaque) >= AUTO_OPAQUE_FLOOR, opaque
    assert np.mean(transparent) >= AUTO_TRANSPARENT_FLOOR, transparent


TABLETOP = ROOT / "perception" / "models" / "segmentation_tabletop.pt"
TABLETOP_OPAQUE_FLOOR = 0.85  # measured 0.881 (benchmarks/README.md, "The tabletop weights")
TABLETOP_TRANSPARENT_FLOOR = 0.65  # measured 0.684 (0.669 before session 8's two changes)
TABLETOP_DIMS_FLOOR = 12  # of the 19 crops whose view allows it; measured 14 (mixed2: 8)


@pytest.mark.skipif(not REAL.is_dir(), reason="../shared/corsmal/real not present")
def test_real_containers_on_a_table_with_the_tabletop_weights_floor() -> None:
    """segmentation_tabletop.pt with ``auto`` on the real-container crops (no person in
    view, its use): IoU floors, and the dimensions within 10 % as a solid of revolution
    (:func:`pipeline.evaluate_real.dimension_scores`, the mask on the container) where the
    label's own silhouette allows it."""
    import re

    from perception.filling.model import FillingClassifier
    from perception.segmentation import ContainerSegmenter
    from pipeline.evaluate_real import within_target

    seg, classifier = ContainerSegmenter.load(TABLETOP), FillingClassifier.load_default()
    dims = read_dimensions(REAL / "containers" / "dimensions.csv")
    ious: dict[bool, list[float]] = {False: [], True: []}
    within = allowed = 0
    for img in load_labels(LABELS):
        found = re.fullmatch(r"containers/object_(\d+)\.jpeg", img.path)
        if found is None:
            continue
        frame = cv2.imread(str(REAL / img.path), cv2.IMREAD_COLOR)
        (row,), _ = evaluate_image(img, frame, seg, ("auto",), dims[int(found[1])], None,
                                   frozenset(), classifier)  # fmt: skip
        ious[bool(img.transparent)].append(row["iou"])
        if row["solid_allows"]:
            allowed += 1
            within += within_target(row)
    assert np.mean(ious[False]) >= TABLETOP_OPAQUE_FLOOR, ious[False]
    assert np.mean(ious[True]) >= TABLETOP_TRANSPARENT_FLOOR, ious[True]
    assert allowed == 19 and within >= TABLETOP_DIMS_FLOOR, (within, allowed)
