"""``handover lode``: LoDE on one stereo pair of images (masks given or segmented here).

>>> import inspect; "calib1" in inspect.signature(lode_pair).parameters
True
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from perception.container_masks import REAL_FOOTAGE_REFINE
from perception.lode import estimate
from perception.perceive import box_centre_px
from perception.triangulation import triangulate
from replay.calibration import load_calibration
from replay.errors import InputError


def read_image(path: Path, flags: int) -> NDArray[np.uint8]:
    """An image file read by OpenCV with ``flags``; :class:`InputError` when missing or
    unreadable."""
    import cv2

    if not Path(path).is_file():
        raise InputError(f"{path}: image not found")
    img = cv2.imread(str(path), flags)
    if img is None:
        raise InputError(f"{path}: not a readable image (PNG/JPEG)")
    return np.asarray(img, np.uint8)


def _stated_size(path: Path) -> tuple[int, int] | None:
    """The image size (width, height px) a calibration JSON states; None for a CCM pickle
    (it states none) or a JSON without one. The file is already known to load."""
    if Path(path).suffix.lower() != ".json":
        return None
    doc = json.loads(Path(path).read_text())
    if "width_px" not in doc or "height_px" not in doc:
        return None
    return int(doc["width_px"]), int(doc["height_px"])


def _mask_box(mask: NDArray[np.bool_], where: str) -> NDArray[np.float64]:
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        raise InputError(f"{where}: the container mask is empty")
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float64)


def read_mask(path: Path, image: NDArray[np.uint8], what: str = "mask") -> NDArray[np.bool_]:
    """A binary PNG (> 127 is set) the size of ``image``; :class:`InputError` otherwise."""
    import cv2

    m = read_image(path, cv2.IMREAD_GRAYSCALE) > 127
    if m.shape != image.shape[:2]:
        raise InputError(f"{path}: {what} size {m.shape[::-1]} differs from its image")
    return np.asarray(m, bool)


def _read_masks(paths: tuple[Path | None, Path | None], imgs: list[NDArray[np.uint8]],
                what: str) -> list[NDArray[np.bool_]] | None:
    """Both binary PNGs of ``--{what}1/2`` (each the size of its image), or None."""
    first, second = paths
    if (first is None) != (second is None):
        raise InputError(f"--{what}1/--{what}2: give both or neither")
    if first is None or second is None:
        return None
    return [read_mask(path, im, what) for path, im in zip((first, second), imgs, strict=True)]


def _hands(images: list[NDArray[np.uint8]]) -> tuple[list[NDArray[np.float64] | None], bool]:
    """The 2D hands found in each image (:func:`perception.mediapipe_hands.hands_in_image`),
    and whether a person is in view (a hand found, or one probably there:
    :func:`~perception.mediapipe_hands.hand_in_view`). Where the hand models are not
    installed: Nones, and a person taken to be there (the weights for scenes with people
    do not take a person for the container; the tabletop ones may), with a warning."""
    import sys

    from perception.hand_models import models_present
    from perception.mediapipe_hands import HandModels, hands_in_image, person_in_view

    if not models_present():
        print("warning: hand models absent (run make install): a person cannot be told "
              "from a table top; segmenting as a scene with people", file=sys.stderr)
        return [None for _ in images], True
    models = HandModels()
    hands = [hands_in_image(models, im) for im in images]
    return hands, person_in_view(models, images, hands)


def segment_views(images: list[NDArray[np.uint8]], weights: Path | None, method: str,
                  crop: bool = False) -> tuple[list[NDArray[np.bool_]], Path]:
    """The container's full-resolution mask in each image by the single-frame perception
    path (:func:`perception.frame_masks.container_masks`: the segmenter, the hands' grip
    and the tracker's start near them, refinement ``method``; each image first placed in
    a canvas when ``crop``, a photo cut tight around the container:
    :func:`~perception.frame_masks.crop_container_masks`), and the weights used:
    ``weights``, or by the scene (:func:`perception.segmentation.scene_weights`: a hand
    in any image, a person; none, a table top). :class:`InputError` where no container
    is found."""
    from perception.frame_masks import container_masks, crop_container_masks
    from perception.segmentation import ContainerSegmenter, scene_weights

    hands, person = _hands(images)
    chosen = weights or scene_weights(person)
    seg = ContainerSegmenter.load(chosen)
    classifier = None
    if method == "auto":
        from perception.filling.model import FillingClassifier

        classifier = FillingClassifier.load_default()
    out = []
    for i, (im, h) in enumerate(zip(images, hands, strict=True)):
        cues = frozenset({"hands"}) if h is not None else frozenset()
        masks_of = crop_container_masks if crop else container_masks
        mask = masks_of(im, seg, (method,), hands_px=h, cues=cues,
                        classifier=classifier)[method]  # fmt: skip
        if not mask.any():
            raise InputError(f"image{i + 1}: no container found; give --mask{i + 1}")
        out.append(mask)
    return out, Path(chosen)


def lode_pair(
    image1: Path,
    image2: Path,
    calib1: Path,
    calib2: Path,
    mask1: Path | None = None,
    mask2: Path | None = None,
    occluder1: Path | None = None,
    occluder2: Path | None = None,
    segmentation_weights: Path | None = None,
    mask_refine: str = REAL_FOOTAGE_REFINE,
) -> dict[str, Any]:
    """Run LoDE on a stereo pair; returns a JSON-ready dict (dimensions mm/mL, centre m).

    ``occluder1/2``: binary PNGs of what is in front of the container in each view (a
    hand), which LoDE treats as unknown rather than background. Without masks, each view
    is segmented (:func:`segment_views`) with ``segmentation_weights`` (default: by the scene,
    a person in view or a table top) and refined by ``mask_refine``
    (:data:`perception.refine.REFINEMENTS`)."""
    import cv2

    imgs = [read_image(image1, cv2.IMREAD_COLOR), read_image(image2, cv2.IMREAD_COLOR)]
    cals = [load_calibration(calib1), load_calibration(calib2)]
    for i, (path, im) in enumerate(zip((calib1, calib2), imgs, strict=True)):
        size, stated = (im.shape[1], im.shape[0]), _stated_size(path)
        if stated is not None and stated != size:
            raise InputError(f"--calib{i + 1} {path}: is for {stated[0]}x{stated[1]} images, "
                             f"image{i + 1} is {size[0]}x{size[1]}; give the calibration of "
                             "that image size")  # fmt: skip
    cals = [
        dataclasses.replace(c, width_px=im.shape[1], height_px=im.shape[0])
        for c, im in zip(cals, imgs, strict=True)
    ]
    given = _read_masks((mask1, mask2), imgs, "mask")
    used: Path | None = None
    if given is not None:
        masks, source = given, "given"
    else:
        masks, used = segment_views(imgs, segmentation_weights, mask_refine)
        source = "segmented"
    occ = _read_masks((occluder1, occluder2), imgs, "occluder")
    boxes = [_mask_box(m, f"mask{i + 1}") for i, m in enumerate(masks)]
    p1, p2 = cals[0].projection, cals[1].projection
    centre = triangulate(p1, p2, box_centre_px(boxes[0]), box_centre_px(boxes[1]), gate_px=None)
    res = estimate(masks[0], masks[1], p1, p2, centre,
                   occluders=None if occ is None else (occ[0], occ[1]))
    if not res.ok:
        raise InputError(f"{image1}, {image2}: LoDE found no consistent container in both masks")
    return {
        "masks": source,
        "segmentation_weights": None if used is None else used.name,
        "mask_refine": None if used is None else mask_refine,
        "centre_m": [float(v) for v in res.center_m],
        "dimensions": {
            "width_top_mm": res.width_top_m * 1000,
            "width_bottom_mm": res.width_bottom_m * 1000,
            "width_max_mm": res.width_max_m * 1000,
            "height_mm": res.height_m * 1000,
            "volume_ml": res.volume_ml,
        },
        "profile_m": res.profile_m.tolist(),
        "n_points": int(len(res.points_m)),
    }
