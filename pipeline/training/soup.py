"""A uniform model soup of segmentation weights: one network, the mean of several.

Fine-tunes of the same weights with different training seeds lie in one basin of the
loss, so their parameters can be averaged (a *uniform soup*): one network, no cost at run
time, and much less of the seed's lottery than any one run (benchmarks/README.md "Zoom on
room backgrounds, and the spread between seeds"). Floating-point tensors (weights and
batch-norm statistics) are averaged in float32; integer buffers (batch-norm step
counters) must agree or the first file's are kept. The soup's metadata names each
ingredient with its sha256.

    python -m pipeline.training.soup A.pt B.pt C.pt D.pt --out soup.pt
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from replay.dataset import atomic_write_bytes
from replay.errors import InputError, cli_main


def mean_state(states: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The parameter-wise mean of state dicts with the same keys and shapes (torch
    tensors; float32 for floating-point entries, integer entries from the first);
    :class:`InputError` when they do not match."""
    import torch

    if not states:
        raise InputError("no weights to average")
    keys = list(states[0])
    out: dict[str, Any] = {}
    for s in states[1:]:
        if list(s) != keys:
            raise InputError("the weights files hold different networks (their parameters "
                             "differ); soup only fine-tunes of one architecture")
    for k in keys:
        ts = [s[k] for s in states]
        if any(t.shape != ts[0].shape for t in ts):
            raise InputError(f"parameter {k}: shapes differ between the weights files")
        if ts[0].is_floating_point():
            out[k] = torch.stack([t.float() for t in ts]).mean(dim=0)
        else:
            out[k] = ts[0].clone()
    return out


def soup(paths: Sequence[Path]) -> Any:
    """A :class:`perception.segmentation.ContainerSegmenter` whose network is the uniform
    soup of the weights files ``paths`` (two or more)."""
    from perception.segmentation import ContainerSegmenter, SegNet

    if len(paths) < 2:
        raise InputError(f"{len(paths)} weights file(s): a soup needs two or more")
    segs = [ContainerSegmenter.load(p) for p in paths]
    net = SegNet()
    net.load_state_dict(mean_state([s.net.float().state_dict() for s in segs]))
    meta = {"soup_of": [{"file": Path(p).name,
                         "sha256": hashlib.sha256(Path(p).read_bytes()).hexdigest()}
                        for p in paths]}
    return ContainerSegmenter(net, meta)


@cli_main
def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pipeline.training.soup W1 W2 ... --out W``."""
    p = argparse.ArgumentParser(prog="segmentation_soup", description=__doc__.split("\n")[0])
    p.add_argument("weights", type=Path, nargs="+", help="segmentation weights files")
    p.add_argument("--out", type=Path, required=True, help="where to write the soup")
    args = p.parse_args(argv)
    seg = soup(args.weights)
    atomic_write_bytes(args.out, seg.save_bytes())
    print(f"wrote {args.out}: the mean of {len(args.weights)} weights files")
    return 0


if __name__ == "__main__":
    sys.exit(main())
