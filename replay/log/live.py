"""Live sinks: watch a run in a Rerun viewer or in Foxglove while it is written.

>>> cfg = LiveConfig(rerun_url="rerun+http://127.0.0.1:9876/proxy", foxglove_port=8765)
>>> cfg.foxglove_address
'ws://127.0.0.1:8765'

A live sink receives exactly the rows the file sinks receive (RunLog hands
every sink the same checked copy), and never touches the files:

* :func:`live_rerun_sink` is a :class:`~replay.log.rerun_sink.RerunSink` on a
  second ``RecordingStream`` (same recording id, same default blueprint) that
  spawns a viewer or connects to a running one over gRPC instead of saving;
  beside an ``.rrd`` the file's sink mirrors it (each batch of columns built once,
  sent on both streams; a viewer that goes away leaves the file's stream alone);
* :func:`~replay.log.foxglove_server.foxglove_sink` is a
  :class:`~replay.log.mcap_sink.McapSink` whose writer publishes every message on a
  Foxglove WebSocket server (the Foxglove SDK) instead of appending it to a file, so
  Foxglove gets the topics,
  schemas and bytes of the ``.mcap``. Static messages (calibrations, meshes,
  the robot's geometry) are sent again to each client that subscribes later.

The Foxglove server has no authentication: whoever reaches its port sees the
run (camera images, the scene, every measurement). It listens on 127.0.0.1
unless ``host`` says otherwise.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import socket
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from replay.errors import InputError
from replay.log.foxglove_server import _FoxgloveWriter, foxglove_sink

if TYPE_CHECKING:
    from replay.log.rerun_sink import RerunSink

DEFAULT_FOXGLOVE_PORT = 8765
DEFAULT_HOST = "127.0.0.1"
SPAWN = "spawn"


@dataclasses.dataclass(frozen=True)
class LiveConfig:
    """Where a run is streamed while it is written.

    ``rerun_url``: ``None`` (no Rerun viewer), :data:`SPAWN` (spawn a viewer) or a
    ``rerun+http://HOST:PORT/proxy`` URL of a running one. ``foxglove_port``: serve
    the run to Foxglove on ``host:foxglove_port`` (``None``: no server; 0: any free
    port).
    """

    rerun_url: str | None = None
    foxglove_port: int | None = None
    host: str = DEFAULT_HOST
    wait_for_client_s: float = 0.0

    @property
    def enabled(self) -> bool:
        """True when at least one live sink is asked for."""
        return self.rerun_url is not None or self.foxglove_port is not None

    @property
    def foxglove_address(self) -> str:
        """``ws://host:port`` of the Foxglove server."""
        return f"ws://{self.host}:{self.foxglove_port}"


def add_live_args(parser: argparse.ArgumentParser) -> None:
    """The ``--live``, ``--connect``, ``--serve-foxglove`` and ``--host`` options."""
    g = parser.add_argument_group("live viewing (the files written are the same)")
    g.add_argument("--live", action="store_true",
                   help="stream the run into a Rerun viewer while it is written (spawns one, "
                        "or see --connect)")  # fmt: skip
    g.add_argument("--connect", metavar="URL", default=None,
                   help="with --live: a running viewer's gRPC proxy, e.g. "
                        "rerun+http://127.0.0.1:9876/proxy (implies --live)")  # fmt: skip
    g.add_argument("--serve-foxglove", metavar="PORT", nargs="?", type=int, default=None,
                   const=DEFAULT_FOXGLOVE_PORT,
                   help="serve the run to Foxglove over its WebSocket protocol "
                        f"(default port {DEFAULT_FOXGLOVE_PORT}; no authentication)")
    g.add_argument("--wait-for-client", metavar="SECONDS", type=float, default=0.0,
                   help="with --serve-foxglove: wait up to SECONDS for a Foxglove client "
                        "before the run starts, then hold each channel's messages until it "
                        "subscribes (up to 10 s), so it misses nothing (default 0: start at "
                        "once)")
    g.add_argument("--host", default=DEFAULT_HOST,
                   help="address the Foxglove server listens on (default 127.0.0.1; anyone "
                        "who reaches a wider one sees the run: images, scene, no auth)")


def live_config(args: argparse.Namespace) -> LiveConfig | None:
    """The :class:`LiveConfig` of parsed :func:`add_live_args` options (None: no live sink)."""
    url = getattr(args, "connect", None)
    live = bool(getattr(args, "live", False)) or url is not None
    port = getattr(args, "serve_foxglove", None)
    host = str(getattr(args, "host", DEFAULT_HOST))
    if url is not None and not (url.startswith(("rerun://", "rerun+http://", "rerun+https://"))
                                and url.rstrip("/").endswith("/proxy")):  # fmt: skip
        raise InputError(f"--connect {url}: not a Rerun gRPC proxy URL; use "
                         "rerun+http://HOST:PORT/proxy")  # fmt: skip
    if port is not None and not 0 <= port <= 65535:
        raise InputError(f"--serve-foxglove {port}: a port is 0..65535 (0 = any free port)")
    if live and url is None and not _can_spawn_viewer():
        raise InputError("--live: no display to spawn a Rerun viewer on; start one where "
                         "there is (rerun) and pass --connect URL")  # fmt: skip
    wait = float(getattr(args, "wait_for_client", 0.0) or 0.0)
    if not 0 <= wait < float("inf"):
        raise InputError(f"--wait-for-client {wait}: seconds, 0 or more")
    cfg = LiveConfig(rerun_url=(url or SPAWN) if live else None, foxglove_port=port, host=host,
                     wait_for_client_s=wait)  # fmt: skip
    return cfg if cfg.enabled else None


def _can_spawn_viewer() -> bool:
    return sys.platform != "linux" or bool(os.environ.get("DISPLAY")
                                           or os.environ.get("WAYLAND_DISPLAY"))  # fmt: skip


def open_live_sinks(config: LiveConfig, recording_id: str, foxglove_mirror: bool = False
                    ) -> tuple[list[Any], _FoxgloveWriter | None]:  # fmt: skip
    """The live sinks of ``config`` for a run whose Rerun recording id is ``recording_id``,
    and with ``foxglove_mirror`` the Foxglove server's writer instead of a sink of its own
    (for the ``.mcap``'s sink to mirror: each message is encoded once for both).

    Raises :class:`~replay.errors.InputError` (one line) when a viewer cannot be
    spawned (no display) or the Foxglove port cannot be bound."""
    sinks: list[Any] = []
    writer: _FoxgloveWriter | None = None
    try:
        if config.foxglove_port is not None:
            if foxglove_mirror:
                writer = _FoxgloveWriter(config.host, config.foxglove_port,
                                         config.wait_for_client_s)  # fmt: skip
                where = f"ws://{writer.host}:{writer.port}"
            else:
                sink = foxglove_sink(config.host, config.foxglove_port, config.wait_for_client_s)
                sinks.append(sink)
                where = sink.path.as_posix().replace(":/", "://")
            print(f"live: Foxglove WebSocket server on {where}"
                  " (open it in Foxglove: Open connection → Foxglove WebSocket)",
                  file=sys.stderr, flush=True)  # fmt: skip
        if config.rerun_url is not None:
            if config.rerun_url == SPAWN and not _can_spawn_viewer():
                raise InputError("--live: no display to spawn a Rerun viewer on; start one "
                                 "where there is (rerun) and pass --connect URL")  # fmt: skip
            if config.rerun_url != SPAWN:
                check_viewer_answers(config.rerun_url)
            sinks.append(live_rerun_sink(recording_id, config.rerun_url))
            where = "a spawned viewer" if config.rerun_url == SPAWN else config.rerun_url
            print(f"live: streaming to Rerun ({where})", file=sys.stderr, flush=True)
    except BaseException:
        for sink in sinks:
            sink.close()
        if writer is not None:
            writer.finish()
        raise
    return sinks, writer


VIEWER_PROBE_S = 2.0
"""How long ``--connect`` waits for the viewer's port to accept a connection, s."""


def check_viewer_answers(url: str) -> None:
    """InputError (one line) unless something accepts TCP connections at the host and port
    of the Rerun gRPC URL ``url`` (``rerun+http://HOST:PORT/proxy``; Rerun's 9876 when no
    port): a run never starts streaming to nobody (Rerun would fail its first flush after 7 s,
    with a traceback)."""
    from urllib.parse import urlsplit

    parts = urlsplit(url.split("+", 1)[-1] if url.startswith("rerun+") else url)
    host, port = parts.hostname or "127.0.0.1", parts.port or 9876
    try:
        with socket.create_connection((host, port), timeout=VIEWER_PROBE_S):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(f"--connect {url}: no Rerun viewer answers at {host}:{port} ({reason}); "
                         "start one (rerun, or rerun --serve-grpc) and try again") from None


def live_rerun_sink(recording_id: str, url: str) -> RerunSink:
    """A :class:`~replay.log.rerun_sink.RerunSink` sending the run's rows to a viewer
    (:data:`SPAWN`: a spawned one; else a gRPC proxy URL), with the default blueprint."""
    import rerun as rr

    from replay.log.blueprint import default_blueprint
    from replay.log.rerun_sink import RerunSink

    def connect(rec: rr.RecordingStream) -> None:
        if url == SPAWN:
            rec.spawn(default_blueprint=default_blueprint())
        else:
            rec.connect_grpc(url, default_blueprint=default_blueprint())

    return RerunSink(Path(url), recording_id, connect=connect)
