"""One table and one figure for several segmentation weights measured on every set.

Reads, per variant NAME under ``--root``, what the three evaluations wrote:
``real_NAME/real_segmentation.csv`` (``benchmarks/eval_real_segmentation.py --methods auto``),
``prod_NAME/products.csv`` (``benchmarks/eval_real_products.py --methods auto``) and
``renders_NAME/evaluation.json`` (``handover evaluate recordings --mask-refine auto --out``),
and writes ``--out``.csv (one row per variant) and ``--out``.png (the real-image IoUs,
the dimension counts and the renders' errors side by side)::

    python benchmarks/compare_seg_variants.py --root /tmp/zoom \\
        --names mixed2,control,zoom --out benchmarks/seg_zoom_variants
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from eval_real_segmentation import summarise  # noqa: E402  (a sibling script)

from pipeline.evaluate_real import rows_csv  # noqa: E402
from replay.dataset import atomic_write_bytes  # noqa: E402
from replay.errors import InputError, cli_main  # noqa: E402
from replay.report.figures import png_bytes  # noqa: E402


def _cell(key: str, v: str) -> Any:
    """A CSV cell back to the evaluation's row type (bool, float or text)."""
    if v in ("True", "False"):
        return v == "True"
    if key in ("image", "method", "container", "cues"):
        return v
    try:
        return float(v)
    except ValueError:
        return v


def read_rows(path: Path) -> list[dict[str, Any]]:
    """Rows of an evaluation CSV with empty cells left out (as the evaluation's own rows
    lack them) and an empty ``container`` or ``transparent`` as None."""
    if not path.is_file():
        raise InputError(f"{path}: not found (run the evaluation with --out first)")
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row = {k: _cell(k, v) for k, v in r.items() if v != ""}
            row.setdefault("container", None)
            row.setdefault("transparent", None)
            out.append(row)
    return out


def variant_row(root: Path, name: str) -> dict[str, Any]:
    """The figures of one variant (``auto`` refinement) on the real frames and crops, the
    product photos and the rendered sample recordings."""
    real = summarise(read_rows(root / f"real_{name}" / "real_segmentation.csv"))["auto"]
    prod = [r for r in read_rows(root / f"prod_{name}" / "products.csv") if r["method"] == "auto"]
    known = [r for r in prod if "within" in r]
    ev = root / f"renders_{name}" / "evaluation.json"
    if not ev.is_file():
        raise InputError(f"{ev}: not found (run handover evaluate with --out first)")
    s = json.loads(ev.read_text())["summary"]
    return {
        "variant": name,
        "products_within_10pct": sum(bool(r["within"]) for r in known),
        "products_known": len(known),
        "products_coin_taken": sum(bool(r.get("coin_taken")) for r in prod),
        "products_median_abs_h_pct": float(np.nanmedian([abs(r["err_h_pct"]) for r in known])),
        "products_median_abs_w_pct": float(np.nanmedian([abs(r["err_w_pct"]) for r in known])),
        "ccm_iou_opaque": real["ccm_iou_opaque"],
        "ccm_iou_transparent": real["ccm_iou_transparent"],
        "crop_iou_opaque": real["crop_iou_opaque"],
        "crop_iou_transparent": real["crop_iou_transparent"],
        "jug_taken": real["jug_taken"],
        "other_taken": real["other_taken"],
        "not_found": real["not_found"],
        "solid_within_10pct_where_allowed": real["solid_within_10pct_where_allowed"],
        "renders_centroid_mm": s["centroid_error_mm"],
        "renders_width_pct": s["width_error_pct"],
        "renders_height_pct": s["height_error_pct"],
        "renders_volume_pct": s["volume_error_pct"],
        "renders_filling_acc": s["filling_accuracy"],
        "renders_mass_g": s["mass_error_g"],
        "renders_lost_frames": s["lost_frames"],
    }


def figure_png(rows: list[dict[str, Any]]) -> bytes:
    """Three panels per variant: real-image IoUs (with the 0.8 / 0.6 targets), the counts
    within 10 % (products, crops' solids where allowed), the renders' errors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r["variant"] for r in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(1, 3, figsize=(max(13.0, 1.5 * len(rows)), 4.2))
    keys = ("ccm_iou_opaque", "ccm_iou_transparent", "crop_iou_opaque", "crop_iou_transparent")
    for k, key in enumerate(keys):
        ax[0].bar(x + (k - 1.5) * 0.2, [r[key] for r in rows], 0.2, label=key)
    ax[0].axhline(0.8, color="k", ls="--", lw=0.8)
    ax[0].axhline(0.6, color="k", ls=":", lw=0.8)
    ax[0].set_title("real images: container IoU (auto)")
    ax[0].set_ylim(0, 1)
    ax[0].legend(fontsize=7, loc="lower left")
    solid = [int(str(r["solid_within_10pct_where_allowed"]).split("/")[0]) for r in rows]
    ax[1].bar(x - 0.2, [r["products_within_10pct"] for r in rows], 0.4,
              label="products within 10 % (of 6)")
    ax[1].bar(x + 0.2, solid, 0.4, label="CCM + crops, solid within 10 % where allowed (of 22)")
    ax[1].set_title("LoDE-style dimensions")
    ax[1].legend(fontsize=7)
    for k, key in enumerate(("renders_centroid_mm", "renders_width_pct", "renders_height_pct",
                             "renders_volume_pct")):
        ax[2].bar(x + (k - 1.5) * 0.2, [r[key] for r in rows], 0.2, label=key[8:])
    ax[2].set_title("sample recordings (renders): median errors")
    ax[2].legend(fontsize=7)
    for a in ax:
        a.set_xticks(x)
        a.set_xticklabels(names, rotation=35, ha="right", fontsize=8)
    return png_bytes(fig)


@cli_main
def main(argv: Sequence[str] | None = None) -> int:
    """``python benchmarks/compare_seg_variants.py --root DIR --names A,B --out PREFIX``."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", type=Path, required=True)
    p.add_argument("--names", required=True, help="comma-separated variant names")
    p.add_argument("--out", type=Path, required=True, help="output prefix (.csv, .png)")
    args = p.parse_args(argv)
    rows = [variant_row(args.root, n) for n in args.names.split(",") if n]
    if not rows:
        raise InputError("--names: give at least one variant")
    atomic_write_bytes(args.out.with_suffix(".csv"), rows_csv(rows))
    atomic_write_bytes(args.out.with_suffix(".png"), figure_png(rows))
    for r in rows:
        print("  ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                        for k, v in r.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
