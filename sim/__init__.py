"""Headless PyBullet handover simulation and the synthetic recording generator.

Importing ``sim`` installs a one-shot import hook so that ``import pybullet`` (wherever it
first happens) does not print PyBullet's ``pybullet build time: ...`` banner (on stderr).
"""

from __future__ import annotations

import contextlib
import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
from collections.abc import Iterator, Sequence
from types import ModuleType
from typing import Any


@contextlib.contextmanager
def _output_silenced() -> Iterator[None]:
    """Send stdout and stderr (file descriptors 1 and 2: C-level prints included) to
    /dev/null, then restore them. Whatever was printed before is flushed first and stays."""
    import ctypes

    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            try:
                yield
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                libc.fflush(None)  # C's stdio buffers (not a tty: fully buffered)
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
    finally:
        for fd in saved:
            os.close(fd)


class _QuietLoader(importlib.abc.Loader):
    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        with _output_silenced():
            return self.inner.create_module(spec)  # type: ignore[no-any-return]

    def exec_module(self, module: ModuleType) -> None:
        with _output_silenced():
            self.inner.exec_module(module)


class _QuietPybullet(importlib.abc.MetaPathFinder):
    """Finds ``pybullet`` with the normal machinery and loads it with its output silenced."""

    def find_spec(self, name: str, path: Sequence[str] | None, target: ModuleType | None = None
                  ) -> importlib.machinery.ModuleSpec | None:
        if name != "pybullet":
            return None
        sys.meta_path.remove(self)  # one shot; also keeps find_spec below from recursing
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        spec.loader = _QuietLoader(spec.loader)
        return spec


if "pybullet" not in sys.modules and not any(isinstance(f, _QuietPybullet)
                                             for f in sys.meta_path):
    sys.meta_path.insert(0, _QuietPybullet())
