"""Benchmark: ``--serve-foxglove --wait-for-client`` with a client that picks its topics.

Run:  nice -n 10 .venv/bin/python benchmarks/bench_live_wait.py [--pairs 5]

The Foxglove app subscribes only to the topics its panels show. This alternates, in one
process, the scripted "low" episode of bench_live.py (≈ 10 s simulated, full logging)
without live sinks ("plain") and served to Foxglove with ``--wait-for-client 30`` and one
client in another thread that takes only :data:`PANEL_TOPICS` (a 3D panel's robot links
and a plot of the joints and of the robot-hand distance) and re-subscribes when the
server answers "Unknown channel ID" (foxglove-sdk 0.30's race right after an
advertisement). Reported: the median wall time of each, their median ratio per pair, and
the share of the taken topics' messages in the run's ``.mcap`` that reached the client.
Before session 7 each channel advertised mid-run held the run up to 1 s waiting for a
subscription that such a client never sends; now a channel's messages are held, not the
run (``replay.log.foxglove_server.HOLD_S``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_live import _client, _free_port, run_once  # noqa: E402  (a sibling script)

PANEL_TOPICS = frozenset({"/world/sim/robot/links", "/robot/joints", "/sim/robot_hand_distance"})
"""What the picky client takes: a 3D panel's robot and two plots."""


def mcap_topics(path: Path) -> dict[str, set[tuple[int, bytes]]]:
    """(log time, payload) per topic of :data:`PANEL_TOPICS` in an ``.mcap``."""
    from mcap.reader import make_reader

    out: dict[str, set[tuple[int, bytes]]] = defaultdict(set)
    with open(path, "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages():
            if channel.topic in PANEL_TOPICS:
                out[channel.topic].add((message.log_time, message.data))
    return out


def main() -> None:
    """Alternate plain and served runs; print the figures for benchmarks/README.md."""
    from replay.log.live import LiveConfig

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=5)
    args = ap.parse_args()
    plain, served, ratios, shares = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.pairs):
            wall, _ = run_once(Path(tmp) / f"plain{i}", None)
            port = _free_port()
            got: dict[str, set[tuple[int, bytes]]] = defaultdict(set)
            client = threading.Thread(target=_client, daemon=True,
                                      args=(port, threading.Event(), [0], PANEL_TOPICS, got))
            client.start()
            t0 = time.perf_counter()
            run_once(Path(tmp) / f"served{i}",
                     LiveConfig(foxglove_port=port, wait_for_client_s=30.0))  # fmt: skip
            wall_served = time.perf_counter() - t0
            client.join(timeout=30)
            want = mcap_topics(Path(tmp) / f"served{i}" / "run.mcap")
            n_want = sum(len(v) for v in want.values())
            n_got = sum(len(want[t] & got.get(t, set())) for t in want)
            plain.append(wall)
            served.append(wall_served)
            ratios.append(wall_served / wall)
            shares.append(n_got / max(1, n_want))
            print(f"pair {i + 1}: plain {wall:.2f} s, served {wall_served:.2f} s, "
                  f"{n_got}/{n_want} of the taken topics' messages received", flush=True)
    print(f"median plain {statistics.median(plain):.2f} s, served "
          f"{statistics.median(served):.2f} s, ratio {statistics.median(ratios):.2f}; "
          f"received {min(shares):.1%} (worst pair) of the taken topics' messages")


if __name__ == "__main__":
    main()
