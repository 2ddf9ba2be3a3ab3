"""Committed network weights: one small file format for every model we train.

A weights file is a ``torch.save`` of ``{"format", "state_dict", "meta"}`` with
floating-point tensors stored as float16 (to stay small) and ``meta`` a JSON
string (training set-up and metrics). Loading uses ``weights_only=True``, so
a file cannot run code.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torch import nn

from replay.errors import InputError


def weights_bytes(net: nn.Module, file_format: str, meta: dict[str, Any]) -> bytes:
    """Serialise ``net``'s weights (float16) and ``meta`` under ``file_format``."""
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in net.state_dict().items()}
    buf = io.BytesIO()
    torch.save({"format": file_format, "state_dict": state,
                "meta": json.dumps(meta, sort_keys=True)}, buf)  # fmt: skip
    return buf.getvalue()


class _NotWeightsError(Exception):
    """A torch save that is not one of ours."""


def load_weights(
    path: Path | str, file_format: str, make_net: Callable[[], nn.Module], what: str,
    how_to_make: str,
) -> tuple[nn.Module, dict[str, Any]]:  # fmt: skip
    """(network with the weights of ``path``, its metadata); :class:`InputError` naming the
    file when it is missing (saying ``how_to_make`` it), of another format, or unreadable."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: {what} weights not found; run '{how_to_make}'")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(blob, dict) or "state_dict" not in blob:
            raise _NotWeightsError
        if blob.get("format") != file_format:
            raise ValueError(f"not a {what} weights file")
        net = make_net()
        net.load_state_dict(blob["state_dict"])
        meta = json.loads(blob.get("meta", "{}"))
        if not isinstance(meta, dict):
            raise _NotWeightsError
    except Exception as exc:  # noqa: BLE001 - any failure to read is bad input
        # torch's messages run to several lines, and for a file that is no torch save at
        # all they advise loading it unsafely (or, from its unpickler, are an IndexError)
        if isinstance(exc, OSError):
            reason = f"cannot read: {exc.strerror or type(exc).__name__}"
        elif isinstance(exc, ValueError) and str(exc) == f"not a {what} weights file":
            reason = str(exc)
        elif isinstance(exc, RuntimeError) and "state_dict" in str(exc):
            reason = (f"not a {what} weights file of this network: "
                      + str(exc).strip().splitlines()[0])
        else:
            reason = "not a saved weights file"
        raise InputError(f"{path}: unreadable {what} weights ({reason}); give a .pt written "
                         f"by '{how_to_make}'") from None
    return net, meta
