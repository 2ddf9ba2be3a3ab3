"""Container segmentation scored on real images with hand-drawn polygon labels.

Labels: ``benchmarks/labels/real_segmentation.json`` (polygons of the container,
the jug and other objects in the real CCM frames and the real-container crops of
``../shared/corsmal/real/``; how they were made is written in the file). Per
image, the perception path for one frame (:func:`perception.frame_masks.container_masks`:
the tracker's initialisation on the segmenter's candidates, its container part, then the
full-resolution mask by one refinement of :mod:`perception.refine`) is scored:

- container mask IoU against the label;
- jug confusion: the predicted container covers more of the labelled jug than of
  the labelled container (the track is on the jug);
- dimensions: a single photo has no calibration, so the metric size cannot be
  measured; what can be is the *shape* of the silhouette (:func:`dimension_scores`).
  Assuming a camera at about the container's height (silhouette height ≈ true height, widest row ≈
  true max width), the height follows from the known width and the width from the
  known height: ``h_est = W_true · H_mask / W_mask`` (and the reverse). The same
  numbers from the *label* masks show what the assumption itself costs (the
  top ellipse seen from above adds to the silhouette's height); where they are within
  10 % the single view *allows* the target. The second estimate (``solid_``) treats the
  mask as a solid of revolution seen from above (:mod:`perception.single_view`): turned
  upright, its rim's top arc gives the elevation, which converts the silhouette's
  height into the solid's.

Container crops are tight around the object, far bigger than the network's
working size: each goes through :func:`perception.frame_masks.crop_container_masks`
(placed in an edge-replicated 16:9 canvas, crop height = 65 % of the canvas; the masks
cut back to the crop).
"""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from perception.frame_masks import CROP_FILL, container_masks, crop_container_masks
from replay.errors import InputError


@dataclasses.dataclass(frozen=True)
class LabelledImage:
    """One labelled real image: ``path`` relative to the real folder, polygons (px)."""

    path: str
    size_px: tuple[int, int]  # (width, height)
    transparent: bool | None
    container: str | None
    polygons: dict[str, list[NDArray[np.float64]]]

    @property
    def is_crop(self) -> bool:
        """True for the real-container crops (``containers/object_N.jpeg``)."""
        return self.path.startswith("containers/")

    def mask(self, label: str) -> NDArray[np.bool_]:
        """Union of the ``label`` polygons as a (H, W) mask."""
        w, h = self.size_px
        m = np.zeros((h, w), np.uint8)
        for poly in self.polygons.get(label, []):
            cv2.fillPoly(m, [np.round(poly).astype(np.int32)], 1)
        return m > 0


def rows_csv(rows: list[dict[str, Any]]) -> bytes:
    """Result rows as CSV bytes: every key any row has, in first-seen order, floats to four
    decimals (what the real-image benchmarks write beside their figures)."""
    import io

    keys = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue().encode()


def load_labels(path: Path) -> list[LabelledImage]:
    """Read the polygon label file; :class:`InputError` naming it when unreadable."""
    try:
        doc = json.loads(Path(path).read_text())
        out = []
        for rel, d in doc["images"].items():
            polys: dict[str, list[NDArray[np.float64]]] = {}
            for o in d["objects"]:
                polys.setdefault(o["label"], []).append(np.asarray(o["polygon"], np.float64))
            out.append(LabelledImage(rel, (int(d["size"][0]), int(d["size"][1])),
                                     d.get("transparent"), d.get("container"), polys))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{path}: unreadable label file ({exc})") from None
    return out


def check_real_folder(real: Path) -> Path:
    """``real``, the folder of real CORSMAL images (``../shared/corsmal/real``), when it has
    the containers' ``dimensions.csv``; :class:`InputError` (one line) otherwise."""
    if not (Path(real) / "containers" / "dimensions.csv").is_file():
        raise InputError(f"{real}: real CORSMAL images not found, no "
                         "containers/dimensions.csv (expected ../shared/corsmal/real; give "
                         "--real DIR)")
    return Path(real)


def read_dimensions(path: Path) -> dict[int, tuple[float, float]]:
    """``dimensions.csv`` of the real containers: id → (height mm, width mm)."""
    with open(path, newline="") as f:
        return {int(r["ID"]): (float(r["Height (mm)"]), float(r["Width (mm)"]))
                for r in csv.DictReader(f)}


def mask_iou(a: NDArray[np.bool_], b: NDArray[np.bool_]) -> float:
    """IoU of two masks (NaN when both are empty)."""
    union = int(np.logical_or(a, b).sum())
    return float(np.logical_and(a, b).sum() / union) if union else float("nan")


def silhouette_size_px(mask: NDArray[np.bool_]) -> tuple[float, float]:
    """(height, widest row) of a mask in px; NaN when empty."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return float("nan"), float("nan")
    widths = [np.flatnonzero(r)[-1] - np.flatnonzero(r)[0] + 1 for r in mask[rows]]
    return float(rows[-1] - rows[0] + 1), float(max(widths))


def dims_from_ratio(mask: NDArray[np.bool_], height_mm: float, width_mm: float
                    ) -> tuple[float, float]:
    """(height from the known width, width from the known height), mm, of a silhouette."""
    hp, wp = silhouette_size_px(mask)
    if not (np.isfinite(hp) and wp > 0):
        return float("nan"), float("nan")
    return width_mm * hp / wp, height_mm * wp / hp


def dims_from_solid(mask: NDArray[np.bool_], height_mm: float, width_mm: float
                    ) -> tuple[float, float, float]:
    """As :func:`dims_from_ratio` with the silhouette measured as a solid of revolution
    (:func:`perception.lode_photo.photo_dimensions`, as ``handover lode PHOTO`` measures
    one: turned upright, its height corrected for the viewing elevation the rim's top arc
    shows): (height mm, width mm, sin of the elevation; 0 when no rim is measured)."""
    from perception.lode_photo import photo_dimensions

    d = photo_dimensions(mask, width_mm=width_mm)  # one measurement serves both ways:
    # the width from the known height is height_mm × (width ÷ height), the same ratio
    return d.height_mm, height_mm * width_mm / d.height_mm, d.sin_elevation


WITHIN_PCT = 10.0
"""The issue's dimension target: height and width within this many per cent."""
ON_CONTAINER_IOU = 0.5
"""A mask's dimensions count as within the target only when its IoU with the container's
label is at least this: a mask of another object (the jug, a head) can have the
container's proportions by chance."""


def within_target(row: dict[str, Any], pre: str = "solid_") -> bool:
    """Whether one image's row of :func:`evaluate_image` meets the dimension target: its
    ``pre`` height and width errors (``solid_`` or ``""``, the ratio) within
    :data:`WITHIN_PCT` and its mask on the container (IoU ≥ :data:`ON_CONTAINER_IOU`)."""
    return bool(abs(row[f"{pre}err_h_pct"]) <= WITHIN_PCT
                and abs(row[f"{pre}err_w_pct"]) <= WITHIN_PCT
                and row["iou"] >= ON_CONTAINER_IOU)  # fmt: skip


def dimension_scores(pred: NDArray[np.bool_], label: NDArray[np.bool_],
                     dims_mm: tuple[float, float]) -> dict[str, Any]:
    """Height and width of the predicted and the label masks against the known
    ``dims_mm`` (height, width), per cent: by the silhouette's ratio (``err_h_pct``,
    ``label_err_h_pct``, ...) and by the solid of revolution (the same keys prefixed
    ``solid_``: upright, rim elevation corrected, :func:`dims_from_solid`); whether the
    single view allows the target (``allows`` / ``solid_allows``: the *label's* height and
    width errors within :data:`WITHIN_PCT`) and what the predicted mask adds to the
    label's error (``added_h_pct`` / ``solid_added_h_pct``: predicted height ÷ label
    height − 1, per cent); ``solid_sin_elevation`` / ``label_solid_sin_elevation``."""
    hh, ww = dims_mm
    out: dict[str, Any] = {"true_h_mm": hh, "true_w_mm": ww}
    for pre in ("", "solid_"):
        if pre:
            eh, ew, sin_pred = dims_from_solid(pred, hh, ww)
            lh, lw, sin_label = dims_from_solid(label, hh, ww)
            out.update({"solid_sin_elevation": sin_pred,
                        "label_solid_sin_elevation": sin_label})
        else:
            (eh, ew), (lh, lw) = dims_from_ratio(pred, hh, ww), dims_from_ratio(label, hh, ww)
        le_h, le_w = 100 * (lh - hh) / hh, 100 * (lw - ww) / ww
        out.update({f"{pre}est_h_mm": eh, f"{pre}est_w_mm": ew,
                    f"{pre}err_h_pct": 100 * (eh - hh) / hh,
                    f"{pre}err_w_pct": 100 * (ew - ww) / ww,
                    f"label_{pre}err_h_pct": le_h, f"label_{pre}err_w_pct": le_w,
                    f"{pre}allows": bool(abs(le_h) <= WITHIN_PCT and abs(le_w) <= WITHIN_PCT),
                    f"{pre}added_h_pct": 100 * (eh / lh - 1) if lh > 0 else float("nan")})
    return out


def evaluate_image(img: LabelledImage, frame_bgr: NDArray[np.uint8], segmenter: Any,
                   methods: tuple[str, ...], dims_mm: tuple[float, float] | None,
                   hands_px: NDArray[np.float64] | None = None,
                   cues: frozenset[str] = frozenset(), classifier: Any = None,
                   placement: tuple[float, float] = (CROP_FILL, 0.0)
                   ) -> tuple[list[dict[str, Any]], dict[str, NDArray[np.bool_]]]:
    """Rows of scores (one per method) and the predicted masks (image size) of one image;
    ``hands_px``: 2D hand keypoints found in the image (used by the tracker and, with
    ``cues`` containing ``hands``, by the grip cue); ``classifier``: the filling classifier
    (for the ``auto`` refinement); ``placement``: a crop's fill and shift in its canvas
    (:func:`perception.frame_masks.crop_canvas`)."""
    cpu: dict[str, float] = {}
    if img.is_crop:
        preds = crop_container_masks(frame_bgr, segmenter, methods, hands_px, cues,
                                     classifier, cpu, placement)
    else:
        preds = container_masks(frame_bgr, segmenter, methods, hands_px=hands_px, cues=cues,
                                classifier=classifier, cpu_ms=cpu)
    cont, jug, other = img.mask("container"), img.mask("jug"), img.mask("other")
    rows = []
    for m, pred in preds.items():
        on_c, on_j = int((pred & cont).sum()), int((pred & jug).sum())
        row: dict[str, Any] = {
            "image": img.path, "method": m, "container": img.container,
            "transparent": img.transparent, "found": bool(pred.any()),
            "iou": mask_iou(pred, cont) if cont.any() else float("nan"),
            "cues": ",".join(sorted(cues)) or "none",
            "hands_found": 0 if hands_px is None else int(
                np.isfinite(np.asarray(hands_px)[..., 0]).any(axis=-1).sum()),
            "jug_px": on_j, "jug_taken": bool(on_j > on_c),
            "other_taken": bool(other.any() and (pred & other).sum() > on_c),
            "refine_cpu_ms": cpu.get(m, float("nan")),
        }
        if dims_mm is not None:
            row.update(dimension_scores(pred, cont, dims_mm))
        rows.append(row)
    return rows, preds


def overlay(frame_bgr: NDArray[np.uint8], img: LabelledImage,
            pred: NDArray[np.bool_] | None) -> NDArray[np.uint8]:
    """The frame with the prediction tinted red and the labels' outlines (container
    green, jug blue, other yellow)."""
    out = frame_bgr.copy()
    if pred is not None and pred.any():
        out[pred] = (0.5 * out[pred] + 0.5 * np.array([40, 40, 255])).astype(np.uint8)
    colours = {"container": (0, 220, 0), "jug": (255, 120, 0), "other": (0, 220, 220)}
    for label, polys in img.polygons.items():
        for poly in polys:
            cv2.polylines(out, [np.round(poly).astype(np.int32)], True,
                          colours.get(label, (255, 255, 255)), 2)
    return out
