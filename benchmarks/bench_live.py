"""Benchmark: what live streaming costs a run (``--live --connect`` + ``--serve-foxglove``).

Run:  nice -n 10 .venv/bin/python benchmarks/bench_live.py [--pairs 7] [--workload run]

One process runs the scripted "low" handover (the episode of bench_sim.py: ≈ 10 s of
simulated time, 2,400 physics steps, full logging to .rrd + .mcap) alternately without
and with live sinks: a Rerun stream to a headless gRPC server started here (the pinned
``rerun`` CLI, ``--serve-grpc``, localhost) and a Foxglove WebSocket server (the SDK)
with one client subscribed to every channel (``websockets``, in another process). Pairs
alternate plain, live, plain, live, ... so a change of the machine's load hits both
alike; reported: median wall and CPU seconds (``time.process_time``: this process and
its threads, the Rerun/Foxglove writer threads included; not the client's nor the
server's) of each variant and the median
of the per-pair ratios. Target: live ≤ 1.15 × plain (issue 13). ``--workload run``
alternates ``handover run recordings/demo`` instead (the vision baseline's perception of the
210-frame sample, then the simulation): the run users watch live, where the logging is a
smaller share of the work than in the simulation alone; ``--workload simulate`` alternates
``handover simulate recordings/demo`` (that sample's 16 s handover simulated from its
ground truth, no perception: the simulation of a recording alone).

``--pin``: the gRPC server and the client run on the last CPU and the run on the others
(``os.sched_setaffinity``), so the viewer side's own work does not take the run's cores:
what is left is what streaming costs the run itself (where the time goes; the target's
figure is the unpinned one).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import shutil
import signal
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any


def run_demo(out: Path, live: Any) -> tuple[float, float]:
    """(wall s, CPU s) of ``handover run recordings/demo`` (the vision baseline's perception
    of the 210-frame sample recording, then the simulation, one log) with ``live`` sinks or
    none: the run a user watches live."""
    from perception.perceive import PerceptionConfig
    from pipeline.run import run_recording

    cpu0, wall0 = time.process_time(), time.perf_counter()
    run_recording(REPO / "recordings" / "demo", out, PerceptionConfig(), progress=False,
                  live=live)  # fmt: skip
    return time.perf_counter() - wall0, time.process_time() - cpu0


REPO = Path(__file__).resolve().parents[1]


def run_simulate(out: Path, live: Any) -> tuple[float, float]:
    """(wall s, CPU s) of ``handover simulate recordings/demo`` in this process (the CLI's
    own path: the sample recording's 16 s handover simulated from its ground-truth
    estimates, no perception), streamed with ``live`` (``--connect`` + ``--serve-foxglove``)
    or not: the simulation of a recording, as a user watches it."""
    import contextlib
    import io

    from replay.cli import main as handover

    argv = ["simulate", str(REPO / "recordings" / "demo"), "--out", str(out),
            "--cache-dir", str(out.parent / "cache")]  # fmt: skip
    if live is not None:
        argv += ["--connect", live.rerun_url, "--serve-foxglove", str(live.foxglove_port)]
    cpu0, wall0 = time.process_time(), time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        code = handover(argv)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    if code:
        raise SystemExit(f"handover simulate exited {code}")
    return wall, cpu


def run_once(out: Path, live: Any) -> tuple[float, float]:
    """(wall s, CPU s) of one logged episode, with ``live`` sinks (a LiveConfig) or none."""
    from replay.log import RunLog
    from sim.episode import EpisodeConfig, run_episode
    from sim.scripted import scripted_case

    case = scripted_case("low", n_frames=150)
    cfg = EpisodeConfig(start_frame=120, cache_dir=out.parent / "cache")
    cpu0, wall0 = time.process_time(), time.perf_counter()
    with RunLog(out, recording_id=case.estimates.recording_id, live=live) as log:
        result = run_episode(case.estimates, case.true_mass_kg, cfg, log)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    if result.outcome != "delivered":
        raise SystemExit(f"benchmark episode ended {result.outcome}, expected delivered")
    return wall, cpu


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _pinned(cpus: set[int] | None) -> Any:
    """A ``preexec_fn`` pinning the child to ``cpus`` (None: no pinning)."""
    return None if cpus is None else (lambda: os.sched_setaffinity(0, cpus))


def _grpc_server(saved: Path, cpus: set[int] | None) -> tuple[subprocess.Popen[bytes], str]:
    rerun = str(Path(sys.executable).parent / "rerun")
    port = _free_port()
    proc = subprocess.Popen([rerun, "--serve-grpc", "--port", str(port), "--bind", "127.0.0.1",
                             "--save", str(saved), "--server-memory-limit", "256MiB"],
                            env={**os.environ, "RERUN_ANALYTICS": "0"},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            preexec_fn=_pinned(cpus), start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 30
    while True:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return proc, f"rerun+http://127.0.0.1:{port}/proxy"
        if time.monotonic() > deadline or proc.poll() is not None:
            raise SystemExit("the rerun gRPC server did not start")
        time.sleep(0.1)


def _client(port: int, stop: threading.Event, counts: list[int],
            topics: frozenset[str] | None = None,
            got: dict[str, set[tuple[int, bytes]]] | None = None) -> None:
    """A Foxglove WebSocket client subscribing to every channel (or those of ``topics``, and
    again to one the server calls unknown: foxglove-sdk 0.30's race right after an
    advertisement) until the server closes; ``counts[0]`` counts the messages, ``got``
    collects (log time, payload) per topic."""
    import websockets

    async def main() -> None:
        for _ in range(1000):  # the server starts with the run: retry until it listens
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", max_size=None,
                                              subprotocols=["foxglove.sdk.v1"])  # fmt: skip
                break
            except OSError:
                await asyncio.sleep(0.02)
        else:
            return
        channels: dict[int, dict[str, Any]] = {}
        topic_of_sub: dict[int, str] = {}
        async with ws:
            while True:
                try:
                    msg = await ws.recv()
                except websockets.ConnectionClosed:
                    return
                if isinstance(msg, bytes):
                    counts[0] += 1
                    if got is not None and msg[0] == 0x01:
                        sub, t_ns = struct.unpack_from("<IQ", msg, 1)
                        got.setdefault(topic_of_sub[sub], set()).add((t_ns, bytes(msg[13:])))
                    continue
                doc = json.loads(msg)
                todo: list[dict[str, Any]] = []
                if doc["op"] == "advertise":
                    channels.update({c["id"]: c for c in doc["channels"]})
                    todo = doc["channels"]
                elif doc["op"] == "status" and "Unknown channel ID: " in doc.get("message", ""):
                    cid = int(doc["message"].rsplit(":", 1)[1])
                    todo = [channels[cid]] if cid in channels else []
                subs = []
                for c in todo:
                    if topics is None or c["topic"] in topics:
                        topic_of_sub[len(topic_of_sub) + 1] = str(c["topic"])
                        subs.append({"id": len(topic_of_sub), "channelId": c["id"]})
                if subs:
                    try:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    except websockets.ConnectionClosed:
                        return

    asyncio.run(main())


def main() -> None:
    """Alternate plain and live runs; print the table for benchmarks/README.md."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=7)
    ap.add_argument("--client", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--workload", choices=("episode", "simulate", "run"), default="episode",
                    help="episode: the scripted simulation alone (logging-heavy, the worst "
                         "case); simulate: handover simulate recordings/demo (the sample's "
                         "simulation alone); run: handover run of recordings/demo "
                         "(perception + simulation)")
    ap.add_argument("--pin", action="store_true",
                    help="the viewer side on the last CPU, the run on the others")
    args = ap.parse_args()
    viewer_cpus: set[int] | None = None
    if args.pin and args.client is None:
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) < 2:
            raise SystemExit("--pin needs two CPUs or more")
        viewer_cpus = {cpus[-1]}
        os.sched_setaffinity(0, set(cpus[:-1]))
    if args.client is not None:  # the Foxglove client, in its own process (its CPU is not
        counts = [0]             # the run's)
        _client(args.client, threading.Event(), counts)
        print(counts[0])
        return
    from replay.log.live import LiveConfig

    tmp = Path(tempfile.mkdtemp(prefix="bench_live_"))
    server, url = _grpc_server(tmp / "received.rrd", viewer_cpus)
    plain: list[tuple[float, float]] = []
    live: list[tuple[float, float]] = []
    received: list[int] = []
    try:
        work = {"run": run_demo, "simulate": run_simulate, "episode": run_once}[args.workload]
        work(tmp / "warm", None)  # CoACD cache, imports, models
        for k in range(args.pairs):
            plain.append(work(tmp / f"plain{k}", None))
            port = _free_port()
            client = subprocess.Popen([sys.executable, __file__, "--client", str(port)],
                                      stdout=subprocess.PIPE, text=True,
                                      preexec_fn=_pinned(viewer_cpus))  # fmt: skip
            live.append(work(tmp / f"live{k}", LiveConfig(rerun_url=url, foxglove_port=port)))
            out, _ = client.communicate(timeout=60)
            received.append(int(out.strip() or 0))
            print(f"pair {k}: plain {plain[-1][0]:.2f} s, live {live[-1][0]:.2f} s wall "
                  f"(Foxglove client got {received[-1]} messages)", file=sys.stderr)
    finally:
        os.killpg(server.pid, signal.SIGINT)  # the rerun script and the viewer it runs
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
        saved = (tmp / "received.rrd").stat().st_size if (tmp / "received.rrd").exists() else 0
        shutil.rmtree(tmp, ignore_errors=True)

    def med(rows: list[tuple[float, float]], i: int) -> float:
        return statistics.median(r[i] for r in rows)

    wall_ratio = statistics.median(b[0] / a[0] for a, b in zip(plain, live, strict=True))
    cpu_ratio = statistics.median(b[1] / a[1] for a, b in zip(plain, live, strict=True))
    print(f"load average (1, 5, 15 min): {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("| variant | wall s (median) | CPU s (median) |")
    print("|---|---|---|")
    print(f"| plain (rrd + mcap) | {med(plain, 0):.2f} | {med(plain, 1):.2f} |")
    print(f"| + live (Rerun gRPC + Foxglove, 1 client) | {med(live, 0):.2f} | {med(live, 1):.2f} |")
    print(f"| live / plain, median of {args.pairs} pairs | {wall_ratio:.3f} | {cpu_ratio:.3f} |")
    print(f"Foxglove client: median {statistics.median(received):.0f} messages per run; "
          f"Rerun server saved {saved / 1e6:.1f} MB over all runs")
    print(f"target live/plain ≤ 1.15: {'met' if wall_ratio <= 1.15 else 'NOT met'} (wall)")


if __name__ == "__main__":
    main()
