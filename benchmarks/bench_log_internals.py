"""Benchmark: what the private library paths of the log writers and readers save.

* MCAP write: the issue-#2 episode of ``bench_logging.py`` written to ``.mcap``
  with :class:`replay.log.mcap_wire.FastWriter` (mcap 1.6 internals: appends
  without a record object per message, a compression per chunk group) against
  the same sink on ``mcap.writer.Writer``'s public API only (``add_message``,
  ``flush``; one compression for every chunk, lz4, as the light chunks use).
  Pairs alternate in one process; the medians and the median of the per-pair
  ratios are printed.
* Reads of the written file (``.mcap`` of each writer, scalar channels), so a
  public-API file is also checked to read back the same.
* ``.rrd`` scalar read time of the current reader (``--rrd-only`` prints just
  this, to compare two checkouts in alternating processes).

Run: ``nice -n 10 .venv/bin/python benchmarks/bench_log_internals.py [--pairs 7]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_logging import ROBOT_SCALARS, SCALAR_ENTITIES, log_episode, make_data  # noqa: E402

from replay.log import mcap_wire, read_episode  # noqa: E402


class PublicWriter(Writer):
    """The two calls :class:`~replay.log.mcap_sink.McapSink` makes, on the public API."""

    def add_message_fast(self, channel_id: int, t_ns: int, data: bytes, sequence: int) -> None:
        """One public ``add_message`` (log time = publish time)."""
        self.add_message(channel_id, t_ns, data, t_ns, sequence)

    def end_chunk(self, compression: CompressionType) -> None:
        """``flush()``: the chunk is compressed with the writer's one compression."""
        self.flush()  # type: ignore[no-untyped-call]


def _public_writer(stream: Any, **kw: Any) -> PublicWriter:
    return PublicWriter(stream, **{**kw, "compression": CompressionType.LZ4})


def _read_s(path: Path, entities: list[str], repeat: int) -> float:
    read_episode(path, entities=entities)  # warm
    walls = []
    for _ in range(repeat):
        t = time.perf_counter()
        read_episode(path, entities=entities)
        walls.append(time.perf_counter() - t)
    return float(np.median(walls))


def main() -> int:
    """Run the benchmark and print a JSON summary."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=7, help="alternating write pairs")
    ap.add_argument("--read-repeat", type=int, default=20)
    ap.add_argument("--rrd-only", action="store_true", help="only the .rrd scalar read")
    args = ap.parse_args()
    data = make_data("av1", np.random.default_rng(0))
    scalars = [e.path for e in SCALAR_ENTITIES + ROBOT_SCALARS]
    res: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        if args.rrd_only:
            log_episode(Path(tmp) / "rrd", ("rrd",), data, "av1")
            res["read_scalars_rrd_median_s"] = round(
                _read_s(Path(tmp) / "rrd" / "run.rrd", scalars, args.read_repeat), 4)
            print(json.dumps(res))
            return 0
        fast_writer = mcap_wire.FastWriter
        walls: dict[str, list[float]] = {"fast": [], "public": []}
        cpus: dict[str, list[float]] = {"fast": [], "public": []}
        for i in range(args.pairs):
            order = ("fast", "public") if i % 2 == 0 else ("public", "fast")
            for label in order:
                mcap_wire.FastWriter = fast_writer if label == "fast" else _public_writer  # type: ignore[misc,assignment]
                try:
                    wall, cpu = log_episode(Path(tmp) / label, ("mcap",), data, "av1")
                finally:
                    mcap_wire.FastWriter = fast_writer  # type: ignore[misc]
                walls[label].append(wall)
                cpus[label].append(cpu)
        for label in walls:
            res[f"write_mcap_{label}_wall_median_s"] = round(float(np.median(walls[label])), 3)
            res[f"write_mcap_{label}_cpu_median_s"] = round(float(np.median(cpus[label])), 3)
            res[f"bytes_{label}"] = (Path(tmp) / label / "run.mcap").stat().st_size
        ratios = [p / f for p, f in zip(walls["public"], walls["fast"], strict=True)]
        res["public_over_fast_wall_per_pair"] = [round(r, 2) for r in ratios]
        res["public_over_fast_wall_median"] = round(float(np.median(ratios)), 3)
        cpu_ratios = [p / f for p, f in zip(cpus["public"], cpus["fast"], strict=True)]
        res["public_over_fast_cpu_median"] = round(float(np.median(cpu_ratios)), 3)
        eps = {}
        for label in ("fast", "public"):
            path = Path(tmp) / label / "run.mcap"
            res[f"read_scalars_mcap_{label}_median_s"] = round(
                _read_s(path, scalars, args.read_repeat), 4)
            eps[label] = read_episode(path, include_heavy=True)
        for name, ch in eps["fast"].channels.items():
            other = eps["public"].channels[name]
            assert np.array_equal(ch.frames, other.frames), name
            if isinstance(ch.values, np.ndarray):
                assert np.array_equal(ch.values, other.values, equal_nan=True), name
        res["same_episode_read_back"] = True
    print(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
