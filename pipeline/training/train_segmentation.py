"""Reproducible training of the container/jug segmentation network.

Data: whole frames rendered by the recording generator itself from one CCM side view
and one random camera per posed scene (:func:`pipeline.training.segmentation_data.dr_frames`,
``--dr-scenes``); optionally both CCM side views (``--synth-scenes``), wide views of our
mini scene (``--n-mini``) and frames of synthetic CCM-style recordings on disk with their
ground-truth container and jug masks (``--recordings DIR``, repeatable). The held-out
set is ``--val-synth-scenes`` generator scenes of another seed in the CCM side views
(the same set as before the domain randomisation, so the figures compare). A fraction
``--augment`` of the training patches is domain-randomised
(:func:`pipeline.training.segmentation_data.augment`: jug and container looks, procedural
backgrounds and distractors, zoom, white balance, exposure, blur, noise, codec
artefacts); a fraction ``--studio`` is made product-photo-like
(:func:`pipeline.training.segmentation_data.studio_patch`) and a fraction ``--zoom`` is
scaled about the container, in or out, on its own room background
(:func:`pipeline.training.segmentation_data.scale_on_container`); a fraction ``--solids``
gets one more container, a procedural solid of revolution
(:func:`pipeline.training.solids.paste_solid`, with ``--solid-negatives`` and
``--solid-jugs`` drawn the same way as background and jug); one patch is
:func:`pipeline.training.segmentation_data.training_patch`. Frames and labels are
used at about 320 px wide (labels: a block is container/jug when a quarter of it is).
Writes atomically the weights (default
``perception/models/segmentation.pt``), ``<weights>.metrics.json`` (per-step
loss, held-out IoU of container and jug) and ``<weights>.curves.png``.

Seeded, deterministic (torch deterministic algorithms, fixed threads)::

    python -m pipeline.training.train_segmentation --cache /tmp/seg_cache  # committed weights
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import perception
from pipeline.training.data_cache import cached_arrays
from replay.commands._batch import progress_wanted
from replay.dataset import atomic_write_bytes
from replay.errors import InputError, cli_main

DEFAULT_WEIGHTS = Path(perception.__file__).resolve().parent / "models" / "segmentation.pt"
"""Where the committed weights live (no torch import needed to know it)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of the segmentation training script."""
    p.add_argument("--out", type=Path, default=DEFAULT_WEIGHTS)
    p.add_argument("--synth-scenes", type=int, default=0,
                   help="scenes rendered with the recording generator (sim.synth), both CCM "
                        "side views")
    p.add_argument("--dr-scenes", type=int, default=200,
                   help="scenes rendered with the generator from one CCM side view and one "
                        "random camera (pipeline.training.segmentation_data.dr_frames)")
    p.add_argument("--augment", type=float, default=0.8,
                   help="fraction of training patches domain-randomised "
                        "(pipeline.training.segmentation_data.augment); 0 = renders as they are")
    p.add_argument("--studio", type=float, default=0.0,
                   help="fraction of training patches made product-photo-like: zoomed on the "
                        "container, background replaced by a plain light field with a contact "
                        "shadow and a coin-like disc "
                        "(pipeline.training.segmentation_data.studio_patch); 0 = none")
    p.add_argument("--studio-no-zoom", action="store_true",
                   help="studio patches keep the usual crop (no zoom on the container)")
    p.add_argument("--studio-fill", type=float, nargs=2, default=(0.35, 0.85),
                   metavar=("LO", "HI"),
                   help="studio zoom: the container's height as a fraction of the patch's")
    p.add_argument("--zoom", type=float, default=0.0,
                   help="fraction of training patches scaled about the container, in or out, "
                        "on their own room background "
                        "(pipeline.training.segmentation_data.scale_on_container); 0 = none")
    p.add_argument("--zoom-fill", type=float, nargs=2, default=(0.10, 0.85),
                   metavar=("LO", "HI"),
                   help="--zoom: the container's height as a fraction of the patch's "
                        "(log-uniform)")
    p.add_argument("--solids", type=float, default=0.0,
                   help="fraction of training patches given one more container: a procedural "
                        "solid of revolution (cup, tumbler, bottle, stemmed glass; opaque or "
                        "clear) drawn in (pipeline.training.solids.paste_solid); 0 = none")
    p.add_argument("--solid-negatives", type=float, default=0.0,
                   help="--solids: the fraction of those patches also given a shaded object "
                        "of another shape (box, head, arm, blob) as background "
                        "(pipeline.training.solids.paste_negative)")
    p.add_argument("--solid-jugs", type=float, default=0.0,
                   help="--solids: the fraction of those patches also given a CCM-like jug "
                        "(white, dark tape, a handle, any tilt) labelled jug "
                        "(pipeline.training.solids.paste_jug)")
    p.add_argument("--solid-fill", type=float, nargs=2, default=(0.2, 0.9),
                   metavar=("LO", "HI"),
                   help="--solids: a solid's height as a fraction of the patch's (log-uniform)")
    p.add_argument("--solid-tilt", type=float, default=0.0, metavar="DEG",
                   help="--solids: standard deviation of the solids' tilt in the image")
    p.add_argument("--solid-clear-band", type=float, default=0.0, metavar="P",
                   help="--solids: the fraction of clear solids given a printed band (a "
                        "bottle's label)")
    p.add_argument("--solid-dark-tint", type=float, default=0.0, metavar="P",
                   help="--solids: the fraction of tinted clear solids made as dark as a wine "
                        "bottle")
    p.add_argument("--frames-per-scene", type=int, default=4)
    p.add_argument("--val-synth-scenes", type=int, default=25)
    p.add_argument("--cache", type=Path, default=None,
                   help="folder to keep generated frame sets in (reused when present)")
    p.add_argument("--n-mini", type=int, default=0, help="wide renders of our mini scene")
    p.add_argument("--recordings", type=Path, action="append", default=[])
    p.add_argument("--val-recordings", type=Path, action="append", default=[])
    p.add_argument("--val-fraction", type=float, default=0.15,
                   help="held-out fraction when no --val-recordings are given")
    p.add_argument("--every", type=int, default=2, help="use every N-th recording frame")
    p.add_argument("--steps", type=int, default=5000, help="optimiser steps")
    p.add_argument("--batch", type=int, default=12)
    p.add_argument("--patch", type=int, nargs=2, default=(96, 128), metavar=("H", "W"),
                   help="training patch size (low-res px), centred on the container 70%%")
    p.add_argument("--init", type=Path, default=None,
                   help="start from these segmentation weights (fine-tuning) instead of "
                        "random initialisation")
    p.add_argument("--lr", type=float, default=4e-3)
    p.add_argument("--weight-power", type=float, default=0.25,
                   help="class weights = (1 / class frequency) ** this (0 = unweighted)")
    p.add_argument("--dice", type=float, default=1.0,
                   help="weight of a soft-Dice term on the container and jug maps")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the rendered data (its cache key too) and, unless "
                        "--train-seed is given, of the training")
    p.add_argument("--train-seed", type=int, default=None,
                   help="seed of the training alone (patch sampling, augmentation, flips, "
                        "torch), the data staying --seed's: another run on the same data")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--no-progress", action="store_true")


def downscale_labels(labels: NDArray[np.uint8], scale: int) -> NDArray[np.uint8]:
    """Labels (H, W) reduced by ``scale``: a block is container (1) or jug (2) when at least
    a quarter of it is, container winning ties; else background. Pure."""
    h, w = labels.shape[0] // scale, labels.shape[1] // scale
    blocks = labels[: h * scale, : w * scale].reshape(h, scale, w, scale)
    cont = (blocks == 1).mean(axis=(1, 3))
    jug = (blocks == 2).mean(axis=(1, 3))
    out = np.zeros((h, w), np.uint8)
    out[jug >= 0.25] = 2
    out[cont >= 0.25] = 1
    return out


def recording_frames(roots: Sequence[Path], every: int, scale: int, progress: bool
                     ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """Frames (N, h, w, 3) at about 320 px wide (:func:`perception.segmentation.scale_for`;
    ``scale`` is unused, kept for the call signature) and labels (N, h, w) of every
    recording under ``roots``."""
    from tqdm import tqdm

    from perception.segmentation import downscale, scale_for
    from pipeline.training.filling_dataset import read_video_bgr
    from replay.dataset import GroundTruth, list_recordings

    xs, ys = [], []
    recs = [r for root in roots for r in list_recordings(Path(root))]
    for rec in tqdm(recs, desc="recording frames", disable=not progress, leave=False):
        if not rec.ground_truth.exists():
            continue
        gt = GroundTruth.load(rec.ground_truth)
        for v, cam in enumerate((1, 2)):
            for f, frame in enumerate(read_video_bgr(rec.video(cam))):
                if f % every or f >= gt.n_frames:
                    continue
                lab = np.zeros(frame.shape[:2], np.uint8)
                lab[gt.jug_masks[f, v]] = 2
                lab[gt.container_masks[f, v]] = 1
                k = scale_for(frame.shape[1])
                xs.append(downscale(frame, k))
                ys.append(downscale_labels(lab, k))
    if not xs:
        return np.zeros((0, 1, 1, 3), np.uint8), np.zeros((0, 1, 1), np.uint8)
    return np.stack(xs), np.stack(ys)


def mini_frames(n: int, seed: int, size: tuple[int, int], progress: bool
                ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """``n`` wide renders (h, w) of our mini scene with labels."""
    from tqdm import tqdm

    from pipeline.training.filling_dataset import _plan
    from pipeline.training.render import MiniScene, SceneParams
    from replay.containers import CONTAINERS

    rng = np.random.default_rng(seed)
    h, w = size
    xs = np.zeros((n, h, w, 3), np.uint8)
    ys = np.zeros((n, h, w), np.uint8)
    with MiniScene(seed) as scene:
        for i, (cid, ft, lv) in enumerate(tqdm(list(_plan(n, rng, tuple(CONTAINERS))),
                                               desc="mini frames", disable=not progress,
                                               leave=False)):
            xs[i], ys[i] = scene.render(SceneParams(cid, ft, lv), rng, w, h, crop=False)
    return xs, ys


def soft_dice_loss(logits: Any, labels: Any) -> Any:
    """Mean (1 − soft Dice) of the container and jug classes over a batch: penalises a
    mask that spills past the object as much as one that falls short (torch tensors)."""
    import torch

    prob = torch.softmax(logits, dim=1)[:, 1:]
    onehot = torch.stack([labels == 1, labels == 2], 1).to(prob.dtype)
    inter = (prob * onehot).sum(dim=(0, 2, 3))
    total = prob.sum(dim=(0, 2, 3)) + onehot.sum(dim=(0, 2, 3))
    return (1 - (2 * inter + 1) / (total + 1)).mean()


def mask_iou(pred: NDArray[np.int64], labels: NDArray[np.uint8], k: int) -> float:
    """IoU of class ``k`` over a whole set."""
    a, b = pred == k, labels == k
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else float("nan")


Frames = tuple[NDArray[np.uint8], NDArray[np.uint8]]
"""Views (N, h, w, 3) BGR and their labels (N, h, w), both uint8."""


def _cached(folder: Path | None, key: str, make: Callable[[], Frames]) -> Frames:
    """``make()`` a (frames, labels) pair, kept as ``folder/key.npz`` when given."""
    def named() -> dict[str, NDArray[np.generic]]:
        x, y = make()
        return {"x": x, "y": y}

    d = cached_arrays(folder, key, named)
    return d["x"].astype(np.uint8, copy=False), d["y"].astype(np.uint8, copy=False)


def _joined(x: NDArray[np.uint8], y: NDArray[np.uint8], x2: NDArray[np.uint8],
            y2: NDArray[np.uint8]) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """Frames and labels ``x2, y2`` appended to ``x, y`` (which may be empty)."""
    if not len(x):
        return x2, y2
    return np.concatenate([x, x2]), np.concatenate([y, y2])


def train(args: argparse.Namespace) -> dict[str, Any]:
    """Load/render data, train, evaluate, write weights + metrics + PNG."""
    import torch
    from torch import nn
    from tqdm import tqdm

    from perception.segmentation import SCALE, ContainerSegmenter, SegNet
    from pipeline.training.segmentation_data import (
        PERSON,
        PatchRecipe,
        StudioConfig,
        dr_frames,
        training_patch,
    )
    from pipeline.training.solids import SolidConfig
    from pipeline.training.synth_source import synth_frames

    train_seed = args.seed if args.train_seed is None else args.train_seed
    torch.manual_seed(train_seed)
    torch.set_num_threads(max(1, args.threads))
    torch.use_deterministic_algorithms(True)
    progress = progress_wanted(args.no_progress)
    fractions = (args.solids, args.solid_negatives, args.solid_jugs, args.solid_clear_band,
                 args.solid_dark_tint)
    if not (all(0 <= f <= 1 for f in fractions)
            and 0 < args.solid_fill[0] <= args.solid_fill[1] <= 1):
        raise InputError(f"--solids {args.solids} --solid-negatives {args.solid_negatives} "
                         f"--solid-jugs {args.solid_jugs} --solid-clear-band "
                         f"{args.solid_clear_band} --solid-dark-tint {args.solid_dark_tint} "
                         f"--solid-fill {args.solid_fill[0]} {args.solid_fill[1]}: give "
                         "fractions in [0, 1] (fill 0 < LO <= HI)")
    if not 0 <= args.zoom <= 1 or not 0 < args.zoom_fill[0] <= args.zoom_fill[1]:
        raise InputError(f"--zoom {args.zoom} --zoom-fill {args.zoom_fill[0]} "
                         f"{args.zoom_fill[1]}: give a fraction in [0, 1] and 0 < LO <= HI")
    for root in [*args.recordings, *args.val_recordings]:
        if not Path(root).is_dir():
            raise InputError(f"{root}: recordings folder not found")
    def synth_set(prefix: str, n_scenes: int, seed_offset: int) -> Frames:
        return _cached(args.cache, f"{prefix}_{n_scenes}_{args.frames_per_scene}_{args.seed}",
                       lambda: synth_frames(n_scenes, args.seed * 1000 + seed_offset,
                                            args.frames_per_scene, SCALE, progress=progress))

    x, y = recording_frames(args.recordings, args.every, SCALE, progress)
    if args.synth_scenes:
        x, y = _joined(x, y, *synth_set("seg", args.synth_scenes, 5))
    if args.dr_scenes:
        x, y = _joined(x, y, *_cached(
            args.cache, f"segdr_{args.dr_scenes}_{args.frames_per_scene}_{args.seed}",
            lambda: dr_frames(args.dr_scenes, args.seed * 1000 + 8, args.frames_per_scene,
                              SCALE, progress=progress)))
    if args.n_mini:
        size = (x.shape[1], x.shape[2]) if len(x) else (180, 320)
        x, y = _joined(x, y, *mini_frames(args.n_mini, args.seed * 1000 + 7, size, progress))
    if len(x) < 4:
        raise InputError("no training frames: give --recordings DIR or --n-mini N")
    rng = np.random.default_rng(train_seed)
    if args.val_recordings or args.val_synth_scenes:
        xv, yv = recording_frames(args.val_recordings, args.every, SCALE, progress)
        if args.val_synth_scenes:
            xv, yv = _joined(xv, yv, *synth_set("segval", args.val_synth_scenes, 6))
    else:
        order = rng.permutation(len(x))
        n_val = max(1, int(len(x) * args.val_fraction))
        xv, yv = x[order[:n_val]], y[order[:n_val]]
        x, y = x[order[n_val:]], y[order[n_val:]]
    freq = np.bincount(np.where(y == PERSON, 0, y).reshape(-1), minlength=3)[:3] / y.size
    inv = np.clip((1.0 / np.maximum(freq, 1e-6)) ** args.weight_power, 1, 30)
    weights = torch.tensor(inv / inv[0], dtype=torch.float32)
    net = SegNet()
    if args.init is not None:
        net.load_state_dict(ContainerSegmenter.load(args.init).net.float().state_dict())
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.steps)
    gen = torch.Generator().manual_seed(train_seed)
    seg = ContainerSegmenter(net)
    history: list[dict[str, Any]] = []
    ph, pw = args.patch
    ph, pw = min(ph, x.shape[1]), min(pw, x.shape[2])
    container_px = [np.argwhere(lab == 1) for lab in y]
    recipe = PatchRecipe(
        augment=args.augment, studio=args.studio, studio_zoom=not args.studio_no_zoom,
        studio_cfg=StudioConfig(fill=(float(args.studio_fill[0]), float(args.studio_fill[1]))),
        zoom=args.zoom, zoom_fill=(float(args.zoom_fill[0]), float(args.zoom_fill[1])),
        solids=args.solids, solid_cfg=SolidConfig(fill=(float(args.solid_fill[0]),
                                                        float(args.solid_fill[1])),
                                                  p_negative=args.solid_negatives,
                                                  p_jug=args.solid_jugs,
                                                  tilt_deg=args.solid_tilt,
                                                  p_clear_band=args.solid_clear_band,
                                                  p_dark_tint=args.solid_dark_tint))

    def batch() -> tuple[Any, Any]:
        idx = rng.integers(len(x), size=args.batch)
        xb = np.empty((args.batch, ph, pw, 3), np.uint8)
        yb = np.empty((args.batch, ph, pw), np.int64)
        for k, i in enumerate(idx):
            xb[k], yb[k] = training_patch(x[i], y[i], container_px[i], (ph, pw), rng, recipe)
        xt = torch.from_numpy(xb).permute(0, 3, 1, 2).float().div_(255.0)
        return xt, torch.from_numpy(yb)

    def predict(frames: NDArray[np.uint8]) -> NDArray[np.int64]:
        net.eval()
        out = []
        with torch.no_grad():
            for i in range(0, len(frames), 16):
                xb = torch.from_numpy(frames[i:i + 16]).permute(0, 3, 1, 2).float().div(255.0)
                lg = nn.functional.interpolate(net(xb), size=xb.shape[2:], mode="bilinear",
                                               align_corners=False)
                out.append(lg.argmax(1).numpy())
        return np.concatenate(out)

    eval_every = max(1, args.steps // 5)
    loss_sum, n_loss = 0.0, 0
    for step in tqdm(range(args.steps), desc="train segmentation", disable=not progress,
                     file=sys.stderr):
        net.train()
        xb, yb = batch()
        flip = torch.rand(len(xb), generator=gen) < 0.5
        xb = torch.where(flip[:, None, None, None], xb.flip(3), xb)
        yb = torch.where(flip[:, None, None], yb.flip(2), yb)
        gain = 1 + (torch.rand(len(xb), 3, 1, 1, generator=gen) - 0.5) * 0.2
        xb = xb * gain + (torch.rand(len(xb), 1, 1, 1, generator=gen) - 0.5) * 0.1
        logits = nn.functional.interpolate(net(xb), size=xb.shape[2:], mode="bilinear",
                                           align_corners=False)
        loss = nn.functional.cross_entropy(logits, yb, weight=weights)
        if args.dice:
            loss = loss + args.dice * soft_dice_loss(logits, yb)
        opt.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]  # torch: unannotated
        opt.step()
        sched.step()
        loss_sum += float(loss.detach())
        n_loss += 1
        if (step + 1) % eval_every == 0 or step + 1 == args.steps:
            pv = predict(xv)
            history.append({"step": step + 1, "loss": loss_sum / n_loss,
                            "val_iou_container": mask_iou(pv, yv, 1),
                            "val_iou_jug": mask_iou(pv, yv, 2)})
            loss_sum, n_loss = 0.0, 0
    settings = {k: (str(v) if isinstance(v, Path) else
                    [str(a) for a in v] if isinstance(v, list) else v)
                for k, v in vars(args).items() if k not in ("func", "command")}
    seg.meta = {"seed": args.seed, "val_iou_container": history[-1]["val_iou_container"],
                "val_iou_jug": history[-1]["val_iou_jug"]}
    metrics = {"settings": settings, "n_train": len(x), "n_val": len(xv),
               "class_weights": weights.tolist(), "history": history}
    out = Path(args.out)
    atomic_write_bytes(out, seg.save_bytes())
    atomic_write_bytes(out.with_suffix(".metrics.json"),
                       json.dumps(metrics, indent=1, sort_keys=True).encode())
    atomic_write_bytes(out.with_suffix(".curves.png"), _curves_png(history))
    return metrics


def _curves_png(history: list[dict[str, Any]]) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["step"] for h in history]
    fig, ax = plt.subplots(1, 2, figsize=(8, 3.2))
    ax[0].plot(ep, [h["loss"] for h in history])
    ax[0].set_title("training loss")
    ax[1].plot(ep, [h["val_iou_container"] for h in history], label="container")
    ax[1].plot(ep, [h["val_iou_jug"] for h in history], label="jug")
    ax[1].set_title("held-out IoU")
    ax[1].legend()
    for a in ax:
        a.set_xlabel("step")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


@cli_main
def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pipeline.training.train_segmentation [ARGS]``."""
    parser = argparse.ArgumentParser(prog="segmentation_train",
                                     description=__doc__.split("\n")[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    m = train(args)
    h = m["history"][-1]
    print(f"wrote {args.out}: held-out IoU container {h['val_iou_container']:.3f}, "
          f"jug {h['val_iou_jug']:.3f} (n_val={m['n_val']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
