"""Container dimensions in mm on the real product photos with a coin (held out, issue #11).

``../shared/corsmal/real/products/*.jpg``: close-up side views of CCM containers on a
white background, a British £1 coin standing beside each (:mod:`perception.coin`:
23.43 mm point to point, 22.90 mm by area). None of our training or tuning ever saw
these photos. Per photo and refinement (``--methods``, as the crops of
``benchmarks/eval_real_segmentation.py``: the same path, :func:`pipeline.evaluate_real.
crop_container_masks`), the segmenter's mask is measured (:mod:`pipeline.evaluate_products`:
height, widest row of the top 20 % and of the bottom 15 %), converted by the coin's mm per
px and compared with the official CCM annotation's sizes (:data:`PRODUCTS`), plus the
ratio-only figure (height from the known top width) that needs no coin. Nothing is tuned
here. Writes ``products.csv``, ``products.png`` (errors per photo), one overlay PNG per
photo (mask red, coin blue) and a montage ``products_overlays.png``; prints a line per
photo and the summary::

    nice -n 10 .venv/bin/python benchmarks/eval_real_products.py --out out/products
    nice -n 10 .venv/bin/python benchmarks/eval_real_products.py \\
        --weights perception/models/segmentation_mixed2.pt --out out/products_mixed2

The photos are CC BY-NC 4.0 (CORSMAL): they are read, never copied into the repo.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from replay.errors import InputError, cli_main

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_REAL = ROOT.parent / "shared" / "corsmal" / "real"
DEFAULT_ANNOTATION = ROOT.parent / "shared" / "corsmal" / "annotations" / \
    "ccm_train_annotation.csv"

PRODUCTS: dict[str, tuple[str | None, tuple[float, float, float] | None, str]] = {
    # file stem: (CCM container id in the official annotation or None,
    #             the container's extent read off the photo by eye, px: height, width at
    #             the top, at the bottom (±2 px), why)
    "red_cup": ("C1", (184, 144, 95), "red plastic party cup, the README's C1; its "
                "h / top width 1.28 vs C1's 1.21, bottom / top 0.66 vs 0.62"),
    "small_white_cup": ("C2", (164, 133, 89), "small white plastic cup, the README's C2; "
                        "DOUBTFUL: its h / top width is 1.23, C2's 1.04 (69 wide, 72 high): "
                        "the widths fit C2 at the coin's scale, the height does not"),
    "small_transparent_cup": ("C3", (173, 138, 105), "small clear ribbed plastic cup, the "
                              "README's C3; h / top width 1.25 vs C3's 1.23"),
    "green_glass": ("C4", (149, 144, 90), "green tumbler glass, the README's C4; h / top "
                    "width 1.03 vs C4's 1.03"),
    "wine_glass": ("C5", (214, 128, 101), "stemmed wine glass, the README's C5; h / top "
                   "width 1.67 vs C5's 1.68, foot / top 0.79 vs 0.83"),
    "champagne_flute_glass": ("C6", (221, 60, 74), "plastic champagne flute, the README's "
                              "C6; foot wider than the rim as C6's (59 vs 49); h / top "
                              "3.68 vs 3.57"),
    "medium_white_cup": (None, None, "a paper cup larger than C2 (~81 x 100 mm at the "
                         "coin's scale): not one of C1-C6; a test-set container, no size "
                         "in the train file"),
    "beer_cup": (None, None, "the paper's 'C7' beer cup; CCM's container 7 in the "
                 "annotation is a food box (193 x 193 x 241): a test-set container, no "
                 "known size"),
    "margarita_glass": (None, None, "the paper's cocktail glass: a test-set container, no "
                        "known size"),
}
"""The photos' containers (the real README names C1-C6; CCM's ids 7-9 are food boxes,
the test containers 10-15 have no public size). Each checked by eye on its photo, and by
its shape: the extents above, read off a 5 px grid at 2x zoom without looking at the
segmenter's masks (the rim's corners, the lowest row, the widest rows of the top 20 %
and the bottom 15 % of rows), give the height / top width ratio to compare with the
annotation's. Those extents also go through the coin's scale as the ``eye`` rows: what
the single view allows when the mask is right."""


def overlay(frame: Any, mask: Any, coin: Any) -> Any:
    """The photo with the container mask tinted red and the coin's pixels blue."""
    out = frame.copy()
    if mask is not None and mask.any():
        out[mask] = (0.5 * out[mask] + 0.5 * np.array([40, 40, 255])).astype(np.uint8)
    if coin is not None:
        out[coin.mask] = (0.5 * out[coin.mask] + 0.5 * np.array([255, 80, 0])).astype(np.uint8)
    return out


def figure_png(rows: list[dict[str, Any]]) -> bytes:
    """Bars per photo with a known size: height and top-width errors (%) by the coin for
    the by-eye extents and each refinement; green band ±10 %."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from replay.report.figures import png_bytes

    known = [r for r in rows if "err_h_pct" in r]
    images = list(dict.fromkeys(r["image"] for r in known))
    methods = list(dict.fromkeys(r["method"] for r in known))
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    width = 0.8 / len(methods)
    for k, m in enumerate(methods):
        by = {r["image"]: r for r in known if r["method"] == m}
        x = np.arange(len(images)) + k * width
        for a, key in zip(ax, ("err_h_pct", "err_w_pct"), strict=True):
            a.bar(x, [np.nan_to_num(by[i][key], nan=-100.0) if i in by else 0
                      for i in images], width, label=m)
    for a, what in zip(ax, ("height", "width at the top"), strict=True):
        a.axhspan(-10, 10, color="g", alpha=0.15)
        a.set_ylim(-100, 40)
        a.set_ylabel(f"{what} error %")
    ax[0].set_title("product photos, mm by the £1 coin (held out; not found = -100)")
    ax[0].legend(fontsize=7, ncol=len(methods))
    ax[1].set_xticks(np.arange(len(images)) + 0.4 - width / 2,
                     [f"{Path(i).stem} ({next(r['container'] for r in known if r['image'] == i)})"
                      for i in images], rotation=20, fontsize=8)
    return png_bytes(fig, dpi=90)


def photo_row(path: Path, cid: str | None, known: tuple[float, float, float] | None,
              weights: Path | None) -> dict[str, Any]:
    """One photo measured as ``handover lode PATH --coin`` measures it
    (:func:`perception.lode_photo.lode_photo`), scored as the masks' extents are (its
    widest diameter against the top width); ``found`` False where the command refuses."""
    from perception.lode_photo import lode_photo
    from pipeline.evaluate_products import extent_scores

    row: dict[str, Any] = {"image": path.name, "container": cid or "", "method": "photo"}
    try:
        doc = lode_photo(path, coin=True, segmentation_weights=weights)
    except InputError as exc:
        return {**row, "found": False, "refused": str(exc)}
    d, s = doc["dimensions"], doc["mm_per_px"]
    row.update({"found": True, "coin_px": doc["coin_diameter_px"],
                "volume_ml": d["volume_ml"], "sin_elevation": doc["sin_elevation"]})
    row.update(extent_scores((d["height_mm"] / s, d["width_max_mm"] / s,
                              d["width_bottom_mm"] / s), s, known))
    return row


@cli_main
def main(argv: list[str] | None = None) -> int:
    """Run the evaluation (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--real", type=Path, default=DEFAULT_REAL)
    p.add_argument("--annotation", type=Path, default=DEFAULT_ANNOTATION)
    p.add_argument("--weights", type=Path, default=None)
    p.add_argument("--methods", default="none,grabcut,revolve,auto")
    p.add_argument("--overlay-method", default="auto")
    p.add_argument("--out", type=Path, default=Path("out/products"))
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--photo", action=argparse.BooleanOptionalAction, default=True,
                   help="also measure each photo as `handover lode PHOTO --coin` does (the "
                        "'photo' rows: the solid of revolution, the coin painted over, the "
                        "weights by the scene unless --weights; default: on)")
    args = p.parse_args(argv)

    import cv2
    import torch

    from perception.coin import find_coin
    from perception.filling.model import FillingClassifier
    from perception.frame_masks import crop_container_masks
    from perception.segmentation import ContainerSegmenter
    from pipeline.evaluate_products import container_sizes_mm, extent_scores, product_scores
    from pipeline.evaluate_real import rows_csv
    from replay.dataset import atomic_write_bytes

    methods = tuple(m for m in args.methods.split(",") if m)
    folder = args.real / "products"
    if not folder.is_dir():
        raise InputError(f"{folder}: product photos not found (expected "
                         "../shared/corsmal/real/products; give --real DIR)")
    sizes = container_sizes_mm(args.annotation)
    torch.set_num_threads(args.threads)
    seg = (ContainerSegmenter.load(args.weights) if args.weights
           else ContainerSegmenter.load_default())
    classifier = FillingClassifier.load_default() if "auto" in methods else None
    args.out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    tiles = []
    for path in sorted(folder.glob("*.jpg")):
        frame = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if frame is None:
            raise InputError(f"{path}: unreadable image")
        cid, eye_px, _why = PRODUCTS.get(path.stem, (None, None, "not in PRODUCTS"))
        known = sizes.get(cid) if cid else None
        coin = find_coin(frame)
        preds = crop_container_masks(frame, seg, methods, classifier=classifier)
        if eye_px is not None and coin is not None:
            r = {"image": path.name, "container": cid or "", "method": "eye",
                 "found": True, "coin_px": coin.diameter_px,
                 "coin_hough_px": coin.hough_diameter_px}
            r.update(extent_scores(eye_px, coin.mm_per_px(), known))
            rows.append(r)
        if args.photo:
            rows.append(photo_row(path, cid, known, args.weights))
        for m, mask in preds.items():
            mm_per_px = coin.mm_per_px() if coin else float("nan")
            r: dict[str, Any] = {"image": path.name, "container": cid or "",
                                 "method": m, "found": bool(mask.any()),
                                 "coin_px": coin.diameter_px if coin else float("nan"),
                                 "coin_hough_px": (coin.hough_diameter_px if coin
                                                   else float("nan"))}
            r.update(product_scores(mask, mm_per_px, known))
            if coin is not None and mask.any():
                on = float((mask & coin.mask).sum())
                r["coin_in_mask_frac"] = on / float(coin.mask.sum())
                r["mask_on_coin_frac"] = on / float(mask.sum())
                r["coin_taken"] = bool(on > 0.5 * float(mask.sum()))
                # + : the coin's lowest row below the container's (nearer a camera above)
                r["coin_below_px"] = float(np.nonzero(coin.mask)[0].max()
                                           - np.nonzero(mask)[0].max())
            rows.append(r)
            e = (" COIN" if r.get("coin_taken") else "") + (
                 f" h {r['err_h_pct']:+.0f}% w {r['err_w_pct']:+.0f}%"
                 f" ratio h {r['ratio_err_h_pct']:+.0f}%" if known else " no known size")
            print(f"{path.name} {m}: coin {r['coin_px']:.1f} px, "
                  f"{r['height_mm']:.0f} x {r['top_width_mm']:.0f} mm{e}", flush=True)
        ov = overlay(frame, preds.get(args.overlay_method), coin)
        tiles.append(ov)
        ok, buf = cv2.imencode(".png", ov)
        atomic_write_bytes(args.out / f"{path.stem}.png", buf.tobytes())
    if not rows:
        raise InputError(f"{folder}: no .jpg photos")
    ok, buf = cv2.imencode(".png", np.hstack(tiles))
    atomic_write_bytes(args.out / "products_overlays.png", buf.tobytes())
    atomic_write_bytes(args.out / "products.csv", rows_csv(rows))
    atomic_write_bytes(args.out / "products.png", figure_png(rows))
    for m in ("eye", *(("photo",) if args.photo else ()), *methods):
        rs = [r for r in rows if r["method"] == m and "within" in r]
        print(f"{m:8s} within 10 % (coin): {sum(r['within'] for r in rs)}/{len(rs)}  "
              f"ratio-only: {sum(r['ratio_within'] for r in rs)}/{len(rs)}  coin taken "
              f"{sum(bool(r.get('coin_taken')) for r in rows if r['method'] == m)}  not found "
              f"{sum(not r['found'] for r in rs)}  median |h| "
              f"{np.nanmedian([abs(r['err_h_pct']) for r in rs]):.1f} %  |w| "
              f"{np.nanmedian([abs(r['err_w_pct']) for r in rs]):.1f} %")
    print(f"wrote {args.out / 'products.csv'}, .png and overlays "
          f"(load average {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
