"""Container segmentation on real images: mask IoU, jug confusion, silhouette dimensions.

Scores the committed segmenter (or ``--weights``, e.g. the domain-randomised
``perception/models/segmentation_dr.pt``) on the real CCM frames and the
real-container crops of ``../shared/corsmal/real/`` against the hand-drawn polygons
of ``benchmarks/labels/real_segmentation.json``, for each refinement of the
full-resolution mask (``--methods``, default all of :data:`perception.refine.REFINEMENTS`;
``auto`` asks the filling classifier whether the container is opaque).
See :mod:`pipeline.evaluate_real` for what is measured and the single-view
assumption behind the dimensions: per image the label masks' own errors beside ours,
whether the single view *allows* the 10 % target (the label within it), what our mask
adds, by the silhouette's ratio and as a solid of revolution seen from above
(:mod:`perception.single_view`); the summary counts ours within 10 % where allowed.
Writes ``real_segmentation.csv``, one overlay PNG per
image (prediction of ``--overlay-method`` tinted red; labels: container green, jug blue),
``real_segmentation.png`` (figure) and prints the summary::

    .venv/bin/python benchmarks/eval_real_segmentation.py --out out/real_seg
    .venv/bin/python benchmarks/eval_real_segmentation.py --hands none --cues none  # before
    .venv/bin/python benchmarks/eval_real_segmentation.py --labels-only --out out/labels

(``--labels-only``: overlays of the labels alone, to check them by eye.) ``--hands
detect`` (default) runs the real hand detector (:class:`perception.mediapipe_hands.
HandTracker`: palm search, then one tracking step, as on a video's next frame) on each
CCM frame; its keypoints go to the tracker's initialisation and, with ``--cues hands``
(default), to the grip cue of :mod:`perception.cues`. Single images have no second
calibrated view, so the stereo and table-plane cues cannot be scored here (they are on
the synthetic recordings: ``handover evaluate recordings``).
The real images are CC BY-NC 4.0 (CORSMAL): they are read, never copied into the repo.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_REAL = ROOT.parent / "shared" / "corsmal" / "real"
DEFAULT_LABELS = ROOT / "benchmarks" / "labels" / "real_segmentation.json"


def summarise(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per method: mean IoU of CCM frames (opaque / transparent) and crops (opaque /
    transparent), jug confusions, median |dimension errors| of the crops."""
    from pipeline.evaluate_real import within_target

    out: dict[str, dict[str, Any]] = {}
    for m in sorted({r["method"] for r in rows}):
        rs = [r for r in rows if r["method"] == m]

        def mean_iou(crop: bool, transparent: bool, rs: list[dict[str, Any]] = rs) -> float:
            v = [r["iou"] for r in rs if r["image"].startswith("containers/") == crop
                 and r["transparent"] is transparent and np.isfinite(r["iou"])]
            return float(np.mean(v)) if v else float("nan")

        dims = [r for r in rs if "err_h_pct" in r]

        def med(key: str, sel: list[dict[str, Any]]) -> float:
            v = [abs(r[key]) for r in sel if np.isfinite(r[key])]
            return float(np.median(v)) if v else float("nan")

        def within(sel: list[dict[str, Any]], pre: str = "") -> str:
            # the mask must be the container's: another object's can have its proportions
            ok = sum(within_target(r, pre) for r in sel if np.isfinite(r[f"{pre}err_h_pct"]))
            return f"{ok}/{len(sel)}"

        def label_within(pre: str = "", dims: list[dict[str, Any]] = dims) -> str:
            return f"{sum(r[f'{pre}allows'] for r in dims)}/{len(dims)}"

        opq = [r for r in dims if not r["transparent"]]
        allowed = [r for r in dims if r["allows"]]
        solid_allowed = [r for r in dims if r["solid_allows"]]
        out[m] = {
            "ccm_iou_opaque": mean_iou(False, False),
            "ccm_iou_transparent": mean_iou(False, True),
            "crop_iou_opaque": mean_iou(True, False),
            "crop_iou_transparent": mean_iou(True, True),
            "jug_taken": sum(r["jug_taken"] for r in rs),
            "other_taken": sum(r["other_taken"] for r in rs),
            "not_found": sum(not r["found"] for r in rs if r["container"] is not None),
            "dim_err_h_median_pct": med("err_h_pct", dims),
            "dim_err_w_median_pct": med("err_w_pct", dims),
            "dim_within_10pct": within(dims),
            "dim_within_10pct_opaque": within(opq),
            "label_err_h_median_pct": med("label_err_h_pct", dims),
            # where the single view allows it: the label's own silhouette within 10 %
            "label_within_10pct": label_within(),
            "dim_within_10pct_where_allowed": within(allowed),
            "added_h_median_pct": med("added_h_pct", dims),
            # the solid of revolution (upright, rim elevation): perception.single_view
            "solid_within_10pct": within(dims, "solid_"),
            "label_solid_within_10pct": label_within("solid_"),
            "solid_within_10pct_where_allowed": within(solid_allowed, "solid_"),
            "solid_err_h_median_pct": med("solid_err_h_pct", dims),
            "label_solid_err_h_median_pct": med("label_solid_err_h_pct", dims),
            "solid_added_h_median_pct": med("solid_added_h_pct", dims),
            "refine_cpu_ms_median_720p": float(np.median(
                [r["refine_cpu_ms"] for r in rs if r["image"].startswith("frames/ccm_s")]
                or [np.nan])),
        }
    return out


def montage(tiles: list[Any]) -> Any:
    """Overlays side by side: the frames (3 a row, 480×270) above the crops (11 a row)."""
    import cv2

    frames = [cv2.resize(t, (480, 270)) for t in tiles if t.shape[0] < t.shape[1]]
    crops = [cv2.resize(t, (130, 236)) for t in tiles if t.shape[0] >= t.shape[1]]
    parts = []
    for group, n in ((frames, 3), (crops, 11)):
        for i in range(0, len(group), n):
            row = group[i:i + n]
            row += [np.zeros_like(row[0])] * (n - len(row))
            parts.append(np.hstack(row))
    width = max(p.shape[1] for p in parts)
    parts = [cv2.resize(p, (width, int(round(p.shape[0] * width / p.shape[1])))) for p in parts]
    return np.vstack(parts)


def figure_png(rows: list[dict[str, Any]]) -> bytes:
    """Bar charts: IoU per image per method, and the crops' height-from-width errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pipeline.evaluate_real import ON_CONTAINER_IOU
    from replay.report.figures import png_bytes

    methods = sorted({r["method"] for r in rows})
    images = list(dict.fromkeys(r["image"] for r in rows))
    fig, ax = plt.subplots(2, 1, figsize=(13, 7.5))
    width = 0.8 / len(methods)
    for k, m in enumerate(methods):
        by = {r["image"]: r for r in rows if r["method"] == m}
        x = np.arange(len(images)) + k * width
        ax[0].bar(x, [by[i]["iou"] if np.isfinite(by[i]["iou"]) else 0 for i in images],
                  width, label=m)
        crops = [i for i in images if "err_h_pct" in by[i]]
        bars = ax[1].bar(np.arange(len(crops)) + k * width,
                         [by[i]["solid_err_h_pct"] if np.isfinite(by[i]["solid_err_h_pct"])
                          else 0 for i in crops], width, label=m)  # fmt: skip
        for bar, i in zip(bars, crops, strict=True):
            if not by[i]["iou"] >= ON_CONTAINER_IOU:  # not counted: not the container's mask
                bar.set_alpha(0.35)
                bar.set_hatch("//")
    first = {r["image"]: r for r in rows if r["method"] == methods[0]}
    dim_images = [i for i in images if "err_h_pct" in first[i]]
    xs = np.arange(len(dim_images)) + 0.4 - width / 2
    ax[1].plot(xs, [first[i]["label_err_h_pct"] for i in dim_images], "kx", ms=5,
               label="label, silhouette ratio")
    ax[1].plot(xs, [first[i]["label_solid_err_h_pct"] for i in dim_images], "ko", ms=4,
               mfc="none", label="label, solid (rim elevation)")
    labels = [Path(i).stem.replace("object_", "obj").replace("ccm_", "") +
              ("*" if next(r for r in rows if r["image"] == i)["transparent"] else "")
              for i in images]
    ax[0].set_xticks(np.arange(len(images)) + 0.4 - width / 2, labels, rotation=70,
                     fontsize=7)
    ax[0].axhline(0.8, color="k", lw=0.6, ls="--")
    ax[0].axhline(0.6, color="grey", lw=0.6, ls=":")
    ax[0].set_ylabel("container IoU")
    ax[0].set_title("real images (* transparent); dashed: targets 0.8 opaque / 0.6 transparent")
    ax[0].legend(fontsize=8)
    crops = [i for i in images if "err_h_pct" in
             next(r for r in rows if r["image"] == i)]
    ax[1].set_xticks(np.arange(len(crops)) + 0.4 - width / 2,
                     [labels[images.index(i)] for i in crops], rotation=70, fontsize=7)
    ax[1].axhspan(-10, 10, color="g", alpha=0.1)
    ax[1].set_ylabel("height from known width, error %")
    for tick, i in zip(ax[1].get_xticklabels(), crops, strict=True):
        if not first[i]["solid_allows"]:
            tick.set_color("grey")
    ax[1].set_title("bars: ours as a solid of revolution (upright, rim elevation); markers: "
                    "the labels' own; green: ±10 %; hatched: mask IoU < "
                    f"{ON_CONTAINER_IOU} (not counted); grey names: the view does not allow "
                    "10 %", fontsize=8)
    ax[1].legend(fontsize=7, ncol=2)
    ax[1].set_ylim(-80, 80)
    return png_bytes(fig, dpi=90)


def main(argv: list[str] | None = None) -> int:
    """Run the evaluation (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--real", type=Path, default=DEFAULT_REAL)
    p.add_argument("--labels", type=Path, default=DEFAULT_LABELS)
    p.add_argument("--weights", default=None,
                   help="segmenter .pt (default: the renders-only one), or 'scene': per image "
                        "as handover lode chooses (perception.segmentation.scene_weights: a "
                        "hand found, the real-footage weights; nobody, the tabletop ones)")
    p.add_argument("--methods", default="none,guided,grabcut,revolve,auto")
    p.add_argument("--overlay-method", default="grabcut")
    p.add_argument("--out", type=Path, default=Path("out/real_seg"))
    p.add_argument("--labels-only", action="store_true")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--hands", choices=("detect", "none"), default="detect",
                   help="2D hands of the CCM frames: the real detector, or none")
    p.add_argument("--cues", default="hands",
                   help="cues combined with the network (perception.cues): hands or none")
    args = p.parse_args(argv)

    import cv2

    from pipeline.evaluate_real import (
        check_real_folder,
        evaluate_image,
        load_labels,
        overlay,
        read_dimensions,
        rows_csv,
    )
    from replay.dataset import atomic_write_bytes
    from replay.errors import InputError

    try:
        labels = load_labels(args.labels)
        dims = read_dimensions(check_real_folder(args.real) / "containers" / "dimensions.csv")
        seg = None
        if not args.labels_only:
            import torch

            from perception.segmentation import ContainerSegmenter

            torch.set_num_threads(args.threads)
            if args.weights == "scene":
                from perception.segmentation import REAL_FOOTAGE_WEIGHTS, TABLETOP_WEIGHTS

                if args.hands != "detect":
                    raise InputError("--weights scene: needs --hands detect (the scene is "
                                     "told by a hand in view)")  # fmt: skip
                by_scene = {True: ContainerSegmenter.load(REAL_FOOTAGE_WEIGHTS),
                            False: ContainerSegmenter.load(TABLETOP_WEIGHTS)}  # fmt: skip
                seg = by_scene[True]
            else:
                seg = (ContainerSegmenter.load(args.weights) if args.weights
                       else ContainerSegmenter.load_default())
        classifier = None
        if seg is not None and "auto" in args.methods.split(","):
            from perception.filling.model import FillingClassifier

            classifier = FillingClassifier.load_default()
        methods = tuple(m for m in args.methods.split(",") if m)
        from perception.pixels import parse_cues

        try:
            cues = parse_cues(args.cues)
        except ValueError as exc:
            raise InputError(f"--cues: {exc}") from None
        if cues - {"hands"}:
            raise InputError("--cues: single images have no second calibrated view; only "
                             "'hands' (or none) applies here")
        hand_models = None
        if args.hands == "detect" and not args.labels_only:
            from perception.mediapipe_hands import HandModels

            hand_models = HandModels()
        args.out.mkdir(parents=True, exist_ok=True)
        rows: list[dict[str, Any]] = []
        tiles: list[Any] = []
        for img in labels:
            frame = cv2.imread(str(args.real / img.path), cv2.IMREAD_COLOR)
            if frame is None:
                raise InputError(f"{args.real / img.path}: unreadable image")
            if (frame.shape[1], frame.shape[0]) != img.size_px:
                raise InputError(f"{args.real / img.path}: image is {frame.shape[1]}x"
                                 f"{frame.shape[0]}, its labels are for {img.size_px}")
            name = img.path.replace("/", "_").rsplit(".", 1)[0] + ".png"
            pred = None
            if seg is not None:
                mid = re.fullmatch(r"containers/object_(\d+)\.jpeg", img.path)
                d = dims.get(int(mid.group(1))) if mid else None
                if img.container == "C1":
                    d = (119.0, 98.0)  # DESIGN §6: C1 height, top width
                hands = None
                if hand_models is not None:
                    from perception.mediapipe_hands import hands_in_image, person_in_view

                    hands = hands_in_image(hand_models, frame)
                if args.weights == "scene":  # as handover lode tells the scene
                    seg = by_scene[person_in_view(hand_models, [frame], [hands])]
                r, preds = evaluate_image(img, frame, seg, methods, d, hands, cues, classifier)
                rows.extend(r)
                pred = preds.get(args.overlay_method)
                print(f"{img.path} ({0 if hands is None else len(hands)} hands): " + "  ".join(
                    f"{x['method']} IoU {x['iou']:.2f}" + (" JUG" if x["jug_taken"] else "")
                    for x in r), flush=True)
            ov = overlay(frame, img, pred)
            tiles.append(ov)
            ok, buf = cv2.imencode(".png", ov)
            atomic_write_bytes(args.out / name, buf.tobytes())
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    ok, buf = cv2.imencode(".png", montage(tiles))
    atomic_write_bytes(args.out / "real_segmentation_overlays.png", buf.tobytes())
    if not rows:
        print(f"wrote label overlays to {args.out}")
        return 0
    atomic_write_bytes(args.out / "real_segmentation.csv", rows_csv(rows))
    atomic_write_bytes(args.out / "real_segmentation.png", figure_png(rows))
    for m, s in summarise(rows).items():
        print(f"{m:8s} " + "  ".join(
            f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in s.items()))
    print(f"wrote {args.out / 'real_segmentation.csv'}, .png and overlays "
          f"(load average {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
