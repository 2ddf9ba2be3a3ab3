"""Reproducible training of the filling classifier (``handover train-filling``).

Generates crops with the recording generator's own renderer
(:func:`pipeline.training.synth_source.synth_crops`), with our mini scene
(:func:`pipeline.training.filling_dataset.render_crops`) and, with ``--recordings DIR``,
from synthetic CCM-style recordings on disk; the held-out set is rendered by
the generator with another seed (other scenes, motions, cameras). It
trains :class:`perception.filling.model.FillingNet` on CPU and writes, atomically:

- the weights (default ``perception/models/filling.pt``, float16, ~170 KB);
- ``<weights>.metrics.json``: settings, per-epoch loss/accuracy, held-out
  accuracy overall and on transparent containers, the confusion matrix;
- ``<weights>.confusion.png``: the held-out confusion matrix.

Seeded and deterministic (torch deterministic algorithms, fixed thread count):
the same arguments give the same weights.

Example::

    handover train-filling --cache /tmp/fcache     # the committed weights (defaults)
    python -m pipeline.training.train_filling --out /tmp/f.pt --n-train 800 --synth-scenes 20 \
        --val-synth-scenes 8 --epochs 2                        # a quick smoke run
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import perception
from pipeline.training.data_cache import cached_arrays
from replay.commands._batch import progress_wanted
from replay.dataset import atomic_write_bytes
from replay.errors import InputError, cli_main
from replay.files import output_file
from replay.schema import FILLING_CLASSES

DEFAULT_WEIGHTS = Path(perception.__file__).resolve().parent / "models" / "filling.pt"
"""Where the committed weights live (no torch import needed to know it)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``handover train-filling``."""
    p.add_argument("--out", type=Path, default=Path("out/filling.pt"),
                   help="weights file (.pt) to write; metrics JSON and PNG beside")
    p.add_argument("--update-committed", action="store_true",
                   help=f"write the committed weights {DEFAULT_WEIGHTS.name} in "
                        "perception/models/ instead (what every run uses)")
    p.add_argument("--n-train", type=int, default=4000,
                   help="training crops from our mini scene (pipeline.training.render)")
    p.add_argument("--synth-scenes", type=int, default=150,
                   help="training scenes rendered with the recording generator (sim.synth)")
    p.add_argument("--frames-per-scene", type=int, default=10,
                   help="crops rendered per mini scene")
    p.add_argument("--n-val", type=int, default=0, help="held-out mini-scene crops")
    p.add_argument("--val-synth-scenes", type=int, default=30,
                   help="held-out scenes rendered with the recording generator (other seed)")
    p.add_argument("--cache", type=Path, default=None,
                   help="folder to keep generated crop sets in (reused when present)")
    p.add_argument("--epochs", type=int, default=10, help="passes over the training crops")
    p.add_argument("--batch", type=int, default=64, help="crops per optimiser step")
    p.add_argument("--lr", type=float, default=3e-3, help="Adam learning rate")
    p.add_argument("--seed", type=int, default=0, help="seed of data order and init")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (fixed)")
    p.add_argument("--recordings", type=Path, action="append", default=[],
                   help="dataset root of synthetic recordings to add crops from (repeatable)")
    p.add_argument("--val-recordings", type=Path, action="append", default=[],
                   help="dataset root of synthetic recordings for the held-out set (repeatable)")
    p.add_argument("--every", type=int, default=3, help="use every N-th recording frame")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _augment(x: Any, gen: Any) -> Any:
    """Random horizontal flip, brightness/contrast and per-channel gain (torch, seeded)."""
    import torch

    n = x.shape[0]
    flip = torch.rand(n, generator=gen) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(3), x)
    gain = 1 + (torch.rand(n, 3, 1, 1, generator=gen) - 0.5) * 0.2
    contrast = 1 + (torch.rand(n, 1, 1, 1, generator=gen) - 0.5) * 0.4
    bright = (torch.rand(n, 1, 1, 1, generator=gen) - 0.5) * 0.16
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    return ((x - mean) * contrast + mean + bright) * gain


def confusion(labels: np.ndarray, preds: np.ndarray, n: int = len(FILLING_CLASSES)) -> np.ndarray:
    """Confusion matrix (n, n): rows true class, columns predicted class."""
    cm = np.zeros((n, n), np.int64)
    np.add.at(cm, (labels, preds), 1)
    return cm


def confusion_png(cm: np.ndarray, title: str) -> bytes:
    """PNG bytes of a confusion matrix plot (matplotlib, Agg)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    ax.imshow(cm, cmap="Blues")
    ax.set_xticks(range(len(FILLING_CLASSES)), FILLING_CLASSES, rotation=45, ha="right")
    ax.set_yticks(range(len(FILLING_CLASSES)), FILLING_CLASSES)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title)
    for i in range(cm.shape[0]):
        for j in range(cm.shape[1]):
            if cm[i, j]:
                ax.text(j, i, str(cm[i, j]), ha="center", va="center", fontsize=7,
                        color="white" if cm[i, j] > cm.max() / 2 else "black")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def evaluate(clf: Any, crops: np.ndarray, labels: np.ndarray,
             container_ids: np.ndarray) -> dict[str, Any]:
    """Accuracy overall and on transparent containers, and the confusion matrix."""
    from pipeline.training.filling_dataset import TRANSPARENT_IDS

    probs = np.concatenate([clf.predict(list(crops[i:i + 256]))
                            for i in range(0, len(crops), 256)]) if len(crops) else np.zeros((0, 8))
    preds = probs.argmax(axis=1)
    transparent = np.isin(container_ids, TRANSPARENT_IDS)
    ok = preds == labels
    return {
        "n": int(len(labels)),
        "accuracy": float(ok.mean()) if len(ok) else float("nan"),
        "accuracy_transparent": float(ok[transparent].mean()) if transparent.any() else None,
        "accuracy_opaque": float(ok[~transparent].mean()) if (~transparent).any() else None,
        "confusion": confusion(labels, preds).tolist(),
    }


def _cached(folder: Path | None, key: str, make: Any) -> Any:
    """``make()`` a CropSet, kept as ``folder/key.npz`` when ``folder`` is given."""
    from pipeline.training.filling_dataset import CropSet

    def arrays() -> dict[str, Any]:
        cs = make()
        return {"crops": cs.crops, "labels": cs.labels, "container_ids": cs.container_ids}

    d = cached_arrays(folder, key, arrays)
    return CropSet(d["crops"].astype(np.uint8, copy=False),
                   d["labels"].astype(np.int64, copy=False),
                   d["container_ids"].astype(np.str_, copy=False))


def train(args: argparse.Namespace) -> dict[str, Any]:
    """Generate data, train, evaluate, write weights + metrics + PNG; returns the metrics."""
    import torch
    from tqdm import tqdm

    from perception.filling.model import FillingClassifier, FillingNet
    from pipeline.training.filling_dataset import CropSet, recording_crops, render_crops
    from pipeline.training.synth_source import synth_crops

    if args.n_train < 8 or args.epochs < 1:
        raise InputError("--n-train/--epochs: need at least 8 crops and 1 epoch")
    torch.manual_seed(args.seed)
    torch.set_num_threads(max(1, args.threads))
    torch.use_deterministic_algorithms(True)
    progress = progress_wanted(args.no_progress)
    parts = [_cached(args.cache, f"mini_{args.n_train}_{args.seed}", lambda: render_crops(
        args.n_train, seed=args.seed * 1000 + 1, progress=progress))]
    if args.synth_scenes:
        parts.append(_cached(args.cache, f"synth_{args.synth_scenes}_{args.frames_per_scene}_"
                             f"{args.seed}", lambda: synth_crops(
            args.synth_scenes, seed=args.seed * 1000 + 3,
            frames_per_scene=args.frames_per_scene, progress=progress)))
    for root in args.recordings:
        if not Path(root).is_dir():
            raise InputError(f"{root}: --recordings is not a folder")
        parts.append(recording_crops(root, every=args.every, seed=args.seed, progress=progress))
    train_set = CropSet.concat(parts)
    val_parts = []
    if args.n_val:
        val_parts.append(_cached(args.cache, f"minival_{args.n_val}_{args.seed}",
                                 lambda: render_crops(args.n_val, seed=args.seed * 1000 + 2,
                                                      progress=progress)))
    if args.val_synth_scenes:
        val_parts.append(_cached(args.cache, f"synthval_{args.val_synth_scenes}_"
                                 f"{args.frames_per_scene}_{args.seed}", lambda: synth_crops(
            args.val_synth_scenes, seed=args.seed * 1000 + 4,
            frames_per_scene=args.frames_per_scene, progress=progress)))
    if not val_parts:
        raise InputError("--n-val/--val-synth-scenes: need a held-out set")
    for root in args.val_recordings:
        val_parts.append(recording_crops(root, every=args.every, seed=args.seed + 1,
                                         progress=progress))
    val_set = CropSet.concat(val_parts)

    x_all = torch.from_numpy(train_set.crops).permute(0, 3, 1, 2).float().div_(255.0)
    y_all = torch.from_numpy(train_set.labels)
    net = FillingNet()
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    steps = args.epochs * ((len(train_set) + args.batch - 1) // args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps)
    gen = torch.Generator().manual_seed(args.seed)
    history = []
    bar = tqdm(total=steps, desc="train filling", disable=not progress, file=sys.stderr)
    for epoch in range(args.epochs):
        net.train()
        order = torch.randperm(len(train_set), generator=gen)
        total, correct, loss_sum = 0, 0, 0.0
        for i in range(0, len(order), args.batch):
            idx = order[i:i + args.batch]
            x = _augment(x_all[idx], gen)
            y = y_all[idx]
            logits = net(x)
            loss = torch.nn.functional.cross_entropy(logits, y, label_smoothing=0.05)
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]  # torch: unannotated
            opt.step()
            sched.step()
            loss_sum += float(loss.detach()) * len(idx)
            correct += int((logits.argmax(1) == y).sum())
            total += len(idx)
            bar.update(1)
        clf = FillingClassifier(net)
        val = evaluate(clf, val_set.crops, val_set.labels, val_set.container_ids)
        history.append({"epoch": epoch + 1, "loss": loss_sum / total,
                        "train_accuracy": correct / total, "val_accuracy": val["accuracy"],
                        "val_accuracy_transparent": val["accuracy_transparent"]})
        bar.set_postfix(loss=f"{loss_sum / total:.3f}", val=f"{val['accuracy']:.3f}")
    bar.close()
    clf = FillingClassifier(net.eval())
    val = evaluate(clf, val_set.crops, val_set.labels, val_set.container_ids)
    settings = {k: (str(v) if isinstance(v, Path) else
                    [str(x) for x in v] if isinstance(v, list) else v)
                for k, v in vars(args).items() if k not in ("func", "command")}
    meta = {"classes": list(FILLING_CLASSES), "settings": settings,
            "n_train": len(train_set), "n_val": len(val_set), "val": val}
    clf.meta = {"classes": list(FILLING_CLASSES), "seed": args.seed,
                "val_accuracy": val["accuracy"],
                "val_accuracy_transparent": val["accuracy_transparent"]}
    out = DEFAULT_WEIGHTS if getattr(args, "update_committed", False) else Path(args.out)
    metrics = {**meta, "history": history}
    atomic_write_bytes(out, clf.save_bytes())
    atomic_write_bytes(out.with_suffix(".metrics.json"),
                       json.dumps(metrics, indent=1, sort_keys=True).encode())
    title = (f"filling, held-out renders: acc {val['accuracy']:.2f}, "
             f"transparent {val['accuracy_transparent'] or float('nan'):.2f}")
    atomic_write_bytes(out.with_suffix(".confusion.png"),
                       confusion_png(np.array(val["confusion"]), title))
    return metrics


def run(args: argparse.Namespace) -> int:
    """Command runner: check the output path, train and print a one-line summary."""
    out = DEFAULT_WEIGHTS if getattr(args, "update_committed", False) else Path(args.out)
    output_file(out, "--out", "filling.pt")  # a bad path: one line, before any training
    metrics = train(args)
    val = metrics["val"]
    print(f"wrote {out}: held-out accuracy {val['accuracy']:.3f} "
          f"(transparent {val['accuracy_transparent']}, n={val['n']})")
    return 0


@cli_main
def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pipeline.training.train_filling [ARGS]`` (same as ``handover train-filling``)."""
    parser = argparse.ArgumentParser(prog="train-filling", description=__doc__.split("\n")[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
