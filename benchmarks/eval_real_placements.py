"""How much the real-container dimension count depends on where a crop sits in its canvas.

``benchmarks/eval_real_segmentation.py`` places each tight crop of a real container in an
edge-replicated canvas at one fill (65 % of the height) and in the middle, and counts the
views whose LoDE height and width (single view, solid of revolution) come within 10 %.
A network sees a different input for every placement, so that count is one draw. This
script measures it under ``--fills`` × ``--shifts`` placements (the weights chosen by the
scene as ``handover lode`` chooses them; the CCM frames are whole frames and are measured
once), and reports the count's mean, spread and range, and per view the share of
placements within the target. Writes ``placements.csv`` (one row per view and placement),
``placements.png`` (a heat map: views × placements, the larger of the two errors; hatched
where the mask is not on the container) and prints the summary::

    .venv/bin/python benchmarks/eval_real_placements.py --out out/placements

The real images are CC BY-NC 4.0 (CORSMAL): they are read, never copied into the repo.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from perception.frame_masks import CROP_FILL
from replay.errors import InputError, cli_main

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_REAL = ROOT.parent / "shared" / "corsmal" / "real"
DEFAULT_LABELS = ROOT / "benchmarks" / "labels" / "real_segmentation.json"
USUAL = (CROP_FILL, 0.0)
"""The placement of every single-placement figure: the crops' fill, centred."""


def heatmap_png(views: list[str], placements: list[str], err: np.ndarray,
                off: np.ndarray, counts: list[int], total: int) -> bytes:
    """Views × placements: the larger |error| (%, 0–30), hatched where IoU < 0.5."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from replay.report.figures import png_bytes

    fig, ax = plt.subplots(figsize=(1.2 + 0.45 * len(placements), 0.8 + 0.28 * len(views)))
    im = ax.imshow(np.clip(err, 0, 30), cmap="RdYlGn_r", vmin=0, vmax=30, aspect="auto")
    for i, j in zip(*np.nonzero(off), strict=True):
        ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///",
                                   edgecolor="k", lw=0))
    for i, j in np.ndindex(err.shape):
        if np.isfinite(err[i, j]) and err[i, j] <= 10 and not off[i, j]:
            ax.text(j, i, "✓", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(placements)),
                  [f"{p}\n{c}/{total}" for p, c in zip(placements, counts, strict=True)],
                  fontsize=6)
    ax.set_yticks(range(len(views)), views, fontsize=7)
    ax.set_xlabel("placement (fill, shift) and the count within 10 % where allowed")
    fig.colorbar(im, ax=ax, label="max(|height|, |width|) error %")
    ax.set_title("LoDE single-view dimensions under crop placements (✓: within 10 %)",
                 fontsize=9)
    fig.tight_layout()
    return png_bytes(fig, dpi=90)


def main(argv: list[str] | None = None) -> int:
    """Run the measurement (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--real", type=Path, default=DEFAULT_REAL)
    p.add_argument("--labels", type=Path, default=DEFAULT_LABELS)
    p.add_argument("--fills", default="0.55,0.6,0.65,0.7,0.75",
                   help="crop heights as fractions of the canvas's")
    p.add_argument("--shifts", default="-0.15,0,0.15",
                   help="crop centres moved right by these fractions of the canvas width")
    p.add_argument("--tabletop-weights", type=Path, default=None,
                   help="weights for the views with nobody in them (default: the committed "
                        "segmentation_tabletop.pt)")
    p.add_argument("--method", default="auto")
    p.add_argument("--out", type=Path, default=Path("out/placements"))
    p.add_argument("--no-progress", action="store_true")
    return run(p.parse_args(argv))


@cli_main
def run(args: argparse.Namespace) -> int:
    """:func:`main`'s work; :class:`InputError` for bad input (one line, exit 2)."""
    import cv2
    import torch
    from tqdm import tqdm

    from perception.filling.model import FillingClassifier
    from perception.mediapipe_hands import HandModels, hands_in_image, person_in_view
    from perception.segmentation import ContainerSegmenter, scene_weights
    from pipeline.evaluate_real import (
        check_real_folder,
        evaluate_image,
        load_labels,
        read_dimensions,
        rows_csv,
        within_target,
    )
    from replay.commands._batch import progress_wanted
    from replay.dataset import atomic_write_bytes

    try:
        fills = [float(v) for v in args.fills.split(",")]
        shifts = [float(v) for v in args.shifts.split(",")]
    except ValueError:
        raise InputError("--fills/--shifts: comma-separated numbers, e.g. 0.6,0.65") from None
    if not all(0.2 <= f <= 1.0 for f in fills) or not all(abs(s) <= 0.4 for s in shifts):
        raise InputError("--fills must lie in 0.2–1 and --shifts in −0.4–0.4")
    torch.set_num_threads(1)
    labels = load_labels(args.labels)
    dims = read_dimensions(check_real_folder(args.real) / "containers" / "dimensions.csv")
    models, classifier = HandModels(), FillingClassifier.load_default()
    segs: dict[Path, Any] = {}
    placements = [(f, s) for f in fills for s in shifts]
    rows: list[dict[str, Any]] = []
    todo = []
    for img in labels:
        mid = re.fullmatch(r"containers/object_(\d+)\.jpeg", img.path)
        d = (119.0, 98.0) if img.container == "C1" else (
            dims.get(int(mid.group(1))) if mid else None)  # fmt: skip
        if d is not None:
            todo.append((img, d))
    progress = tqdm(total=len(todo) * len(placements), desc="views x placements",
                    disable=not progress_wanted(args.no_progress), leave=False)
    for img, d in todo:
        frame = cv2.imread(str(args.real / img.path), cv2.IMREAD_COLOR)
        if frame is None:
            raise InputError(f"{args.real / img.path}: unreadable image")
        hands = hands_in_image(models, frame)
        person = person_in_view(models, [frame], [hands])
        w = args.tabletop_weights if (args.tabletop_weights and not person) else \
            scene_weights(person)
        if Path(w) not in segs:  # each weights file loaded once, not once per view
            segs[Path(w)] = ContainerSegmenter.load(w)
        seg = segs[Path(w)]
        cues = frozenset({"hands"}) if hands is not None else frozenset()
        for fill, shift in placements if img.is_crop else placements[:1]:
            r, _ = evaluate_image(img, frame, seg, (args.method,), d, hands, cues, classifier,
                                  (fill, shift))  # fmt: skip
            for place in ([(fill, shift)] if img.is_crop else placements):
                rows.append({**r[0], "fill": place[0], "shift": place[1],
                             "within": within_target(r[0])})  # fmt: skip
            progress.update(1 if img.is_crop else len(placements))
    progress.close()
    allowed = [r for r in rows if r["solid_allows"]]
    views = sorted({r["image"] for r in allowed}, key=lambda v: (not v.startswith("frames"),
                                                                 len(v), v))  # fmt: skip
    names = [f"{f:g},{s:+g}" for f, s in placements]
    err = np.full((len(views), len(placements)), np.nan)
    off = np.zeros(err.shape, bool)
    for r in allowed:
        i, j = views.index(r["image"]), placements.index((r["fill"], r["shift"]))
        err[i, j] = max(abs(r["solid_err_h_pct"]), abs(r["solid_err_w_pct"]))
        off[i, j] = not r["iou"] >= 0.5
    ok = np.isfinite(err) & (err <= 10) & ~off
    counts = [int(c) for c in ok.sum(axis=0)]
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(args.out / "placements.csv", rows_csv(rows))
    atomic_write_bytes(args.out / "placements.png",
                       heatmap_png([v.split("/")[-1].split(".")[0] for v in views], names,
                                   err, off, counts, len(views)))  # fmt: skip
    c = np.array(counts, float)
    print(f"within 10 % where allowed, over {len(placements)} placements: mean "
          f"{c.mean():.1f} of {len(views)} (sd {c.std(ddof=1) if c.size > 1 else 0:.1f}, "
          f"range {int(c.min())}–{int(c.max())}); at the usual placement "
          f"({USUAL[0]:g}, +0): "
          + (f"{counts[placements.index(USUAL)]}" if USUAL in placements else "not measured"))
    share = ok.mean(axis=1)
    print("per view, share of placements within 10 %: " + ", ".join(
        f"{v.split('/')[-1].split('.')[0]} {s:.0%}" for v, s in zip(views, share, strict=True)))
    print(f"wrote {args.out / 'placements.csv'} and placements.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
