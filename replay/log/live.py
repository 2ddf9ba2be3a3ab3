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
* :func:`foxglove_sink` is a :class:`~replay.log.mcap_sink.McapSink` whose
  writer publishes every message on a Foxglove WebSocket server (the Foxglove
  SDK) instead of appending it to a file, so Foxglove gets the topics,
  schemas and bytes of the ``.mcap``. Static messages (calibrations, meshes,
  the robot's geometry) are sent again to each client that subscribes later.

The Foxglove server has no authentication: whoever reaches its port sees the
run (camera images, the scene, every measurement). It listens on 127.0.0.1
unless ``host`` says otherwise.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import os
import socket
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from replay.errors import InputError

try:  # the Protocol the SDK's server takes; only typing uses it
    from foxglove.websocket import ServerListener as _ServerListener
except ImportError:  # pragma: no cover - foxglove-sdk is a dependency
    _ServerListener = object  # type: ignore[misc,assignment]

if TYPE_CHECKING:
    from replay.log.mcap_sink import McapSink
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
    import socket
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


LINGER_S = 0.15
"""At the end of a run with a Foxglove client, where the kernel's socket queues cannot be
read (not Linux): wait this long before stopping the server (the SDK drops what is still
queued for a client when it stops). A localhost client got its last message 8–31 ms after
the end (5 runs of bench_live's episode, load average ≈ 9 on 2 cores, 2026-12-18)."""
DRAIN_POLL_S = 0.002
DRAIN_QUIET_S = 0.015
DRAIN_QUIET_PER_LOAD_S = 0.01
DRAIN_MAX_S = 1.0
"""On Linux the server stops once every client connection's send queue
(:func:`unsent_bytes`: not yet sent) has stayed empty for :data:`DRAIN_QUIET_S`, plus
:data:`DRAIN_QUIET_PER_LOAD_S` per runnable process per CPU (:func:`runnable_per_cpu`:
the SDK's writer thread, which moves its own queue into the socket, may wait that much
longer for a core), polled every :data:`DRAIN_POLL_S`; at the latest after :data:`DRAIN_MAX_S`. With
Nagle off the queue empties as fast as the client reads, so the quiet time is only for the
SDK's thread (scheduled within a millisecond on an idle core): the client got the run's last
message with 15 ms, also with three busy processes on the 2 cores (tests/replay/test_live.py)."""
HOLD_S = 10.0
"""With ``--wait-for-client``, how long a channel's messages are held for a client that has
not subscribed to it yet (wall time, from when the channel was advertised or the first
client subscribed, whichever is later): held, not lost, so a client slow to subscribe (the
Foxglove app picking topics for its panels, a loaded machine) still gets a channel's first
messages, and the run never waits for it. A channel nobody takes by then is sent on live."""
CLOSE_HOLD_S = 1.0
"""At the end of a run, how long channels still held wait for a client's subscription
(from the end, or from the client's latest subscription while it is still taking
channels; at most :data:`HOLD_S` in all)."""
CONNECT_POLL_S = 0.02
"""How often ``--wait-for-client`` looks for a client's connection, s."""
CONNECT_GRACE_S = 2.0
"""``--wait-for-client``: a client connected this long without subscribing to any of the
first channels (it picks its topics) lets the run start; theirs are held for it."""
HOLD_BYTES = 64 << 20
"""At most this many bytes of held messages per channel (the oldest go first beyond it)."""
BACKLOG_MESSAGES = 1 << 16
"""Messages buffered per Foxglove client (the SDK drops the oldest beyond it): a simulated
second is ~2,000 messages sent at once."""


@dataclasses.dataclass
class _Held:
    """A channel's messages waiting for its first subscription (:data:`HOLD_S`)."""

    since: float  # time.monotonic() when the channel was advertised
    messages: collections.deque[tuple[bytes, int]]  # (data, log time ns), oldest first
    nbytes: int = 0


def _listen_error(host: str, port: int, exc: BaseException) -> str:
    """The one-line message of a Foxglove server that could not start: the host when it is
    not an address of this machine (unknown name, or one it cannot bind), else the port."""
    reason = None
    try:
        infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)
    except (OSError, UnicodeError) as err:
        reason = f"not a host name or address ({err})"
    else:
        family, kind, proto, _, addr = infos[0]
        try:
            with socket.socket(family, kind, proto) as probe:
                probe.bind(addr)
        except OSError as err:
            reason = f"not an address of this machine ({err.strerror or err})"
    if reason is not None:
        return (f"--host {host}: {reason}; give an address to listen on, e.g. 127.0.0.1 "
                "(this machine only) or 0.0.0.0 (all interfaces)")
    return f"--serve-foxglove {port}: cannot listen on {host}:{port} ({exc}); pick another port"


class _FoxgloveWriter:
    """The writer interface :class:`~replay.log.mcap_sink.McapSink` uses, publishing each
    message on a Foxglove WebSocket server instead of writing MCAP records."""

    def __init__(self, host: str, port: int, wait_for_client_s: float = 0.0) -> None:
        import foxglove

        self._wait_s = wait_for_client_s
        self._any_subscription = threading.Event()
        self._client_since: float | None = None  # time.monotonic() a client was first seen
        self._last_subscription: float | None = None  # time.monotonic() of the latest

        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._lock = threading.Lock()
        self._schemas: list[Any] = []
        self._channels: list[Any] = []
        self._static: dict[int, list[bytes]] = {}
        # with --wait-for-client, a channel's messages until a client takes it (by index)
        self._held: dict[int, _Held] | None = {} if wait_for_client_s > 0 else None
        self._subscribed: set[int] = set()  # SDK channel ids a client subscribed to since
        self._subscriptions: set[tuple[int, int]] = set()  # (client id, SDK channel id)
        self._closing = False
        self._drainer: threading.Thread | None = None
        self._clients: set[int] = set()  # client ids whose connection is set TCP_NODELAY
        try:
            self.server = foxglove.start_server(
                name="handover-replay", host=host, port=port, context=self._context,
                server_listener=_Listener(self), message_backlog_size=BACKLOG_MESSAGES)  # fmt: skip
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise InputError(_listen_error(host, port, exc)) from None
        self.host, self.port = host, int(self.server.port)

    def start(self, profile: str, library: str) -> None:  # noqa: D102 - MCAP header: none here
        pass

    def add_metadata(self, name: str, data: dict[str, str]) -> None:  # noqa: D102
        pass

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Keep a schema for the channels that use it; returns its id."""
        self._schemas.append(self._foxglove.Schema(name=name, encoding=encoding, data=data))
        return len(self._schemas)

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:  # fmt: skip
        """Advertise a channel to every client; returns its id. With ``--wait-for-client``
        its messages are held until a client subscribes to it (:data:`HOLD_S`); the run
        goes on meanwhile."""
        channel = self._foxglove.Channel(topic, message_encoding=message_encoding,
                                         schema=self._schemas[schema_id - 1],
                                         metadata=dict(metadata),
                                         context=self._context)  # fmt: skip
        self._channels.append(channel)
        index = len(self._channels) - 1
        if self._held is not None:
            self._held[index] = _Held(time.monotonic(), collections.deque())
        return index

    def add_message_fast(self, channel_id: int, t_ns: int, data: bytes, sequence: int) -> None:
        """Publish one message (log time = sim time, as in the MCAP); on a held channel,
        keep it until the channel is released (:meth:`_release_ready`)."""
        if t_ns == 0:  # static values are logged at time 0: sent again to later subscribers
            self._static.setdefault(channel_id, []).append(data)
        if self._held is not None and channel_id in self._held:
            held = self._held[channel_id]
            if not self._release_ready(channel_id, held, time.monotonic()):
                held.messages.append((data, t_ns))
                held.nbytes += len(data)
                while held.nbytes > HOLD_BYTES and len(held.messages) > 1:
                    held.nbytes -= len(held.messages.popleft()[0])
                return
            self._release(channel_id)
        self._channels[channel_id].log(data, log_time=t_ns)

    def _release_ready(self, index: int, held: _Held, now: float) -> bool:
        """Whether a held channel goes live: a client took it (the SDK has the client's sink
        on it: its subscription callback comes before that, and what is logged in between
        is dropped), or none did within :data:`HOLD_S` of a client's being there."""
        if self._channels[index].has_sinks():
            return True
        first = self._client_since
        return first is not None and now - max(first, held.since) >= HOLD_S

    def _release(self, index: int) -> None:
        """Send a held channel's messages, oldest first, and stop holding it."""
        assert self._held is not None
        held = self._held.pop(index)
        channel = self._channels[index]
        for data, t_ns in held.messages:
            channel.log(data, log_time=t_ns)

    def _release_all(self, wait_s: float | None = None) -> None:
        """Release the held channels that are ready (``wait_s`` None), or every one after
        waiting up to ``wait_s`` for the clients to take them all."""
        if not self._held:
            return
        if wait_s is not None:
            # a client still subscribing (one more channel taken) gets wait_s more, up to
            # HOLD_S in all: a loaded machine can delay it by seconds
            start = time.monotonic()
            deadline = start + wait_s
            while not all(self._channels[i].has_sinks() for i in self._held):
                deadline = max(deadline, (self._last_subscription or 0.0) + wait_s)
                if time.monotonic() >= min(deadline, start + HOLD_S):
                    break
                time.sleep(DRAIN_POLL_S)
        now = time.monotonic()
        for index, held in list(self._held.items()):
            if wait_s is not None or self._release_ready(index, held, now):
                self._release(index)

    def _wait_for_a_client(self, wait_s: float) -> bool:
        """Wait up to ``wait_s`` for a client's first subscription, or for a client that has
        been connected :data:`CONNECT_GRACE_S` without one (it picks its topics and may take
        none of the first channels; theirs are held for it anyway). Whether one came."""
        deadline = time.monotonic() + wait_s
        connected_at: float | None = None
        while not self._any_subscription.is_set():
            now = time.monotonic()
            if connected_at is None and client_connected(self.port):
                connected_at = now
            if connected_at is not None and now - connected_at >= CONNECT_GRACE_S:
                return True
            if now >= deadline:
                return connected_at is not None
            self._any_subscription.wait(min(CONNECT_POLL_S, deadline - now))
        return True

    def end_chunk(self, compression: Any) -> None:
        """At each flush: release the held channels a client took (the first flush, with a
        channel advertised, waits for a client first; nobody came: nothing is held any
        more), and send the static messages of channels subscribed to since."""
        if self._wait_s > 0 and self._channels:
            wait_s, self._wait_s = self._wait_s, 0.0
            if not self._any_subscription.is_set():
                print(f"live: waiting up to {wait_s:g} s for a Foxglove client on "
                      f"ws://{self.host}:{self.port}", file=sys.stderr, flush=True)  # fmt: skip
            if self._wait_for_a_client(wait_s):
                with self._lock:
                    self._client_since = self._client_since or time.monotonic()
            else:  # nobody came: nothing to hold messages for
                self._release_all(0.0)
                self._held = None
        self._release_all()
        with self._lock:
            subscribed, self._subscribed = self._subscribed, set()
        if not subscribed:
            return
        for index, channel in enumerate(self._channels):
            if channel.id() in subscribed:
                for data in self._static.get(index, ()):
                    channel.log(data, log_time=0)

    lingers = True  # closing waits for the clients (RunLog closes this sink last)

    def begin_close(self) -> None:
        """No more messages: start waiting, in the background, for subscribed clients to
        receive what is queued (:func:`drain`; the SDK drops a client's queue when the
        server stops), so the files close meanwhile."""
        if self._closing:
            return
        self._closing = True
        with self._lock:
            clients = bool(self._subscriptions)
        if not clients:
            self._release_all(0.0)  # nobody to wait for
            return
        self._drainer = threading.Thread(target=self._release_and_drain, daemon=True,
                                         name="foxglove-drain")  # fmt: skip
        self._drainer.start()

    def _release_and_drain(self) -> None:
        """The end of a run with a client: channels still held wait for it a little
        (:data:`CLOSE_HOLD_S`) and go out, then the queues drain (:func:`drain`)."""
        self._release_all(CLOSE_HOLD_S)
        drain(self.port)

    def finish(self) -> None:
        """Let subscribed clients receive what is queued, close every channel, stop the server."""
        self.begin_close()
        if self._drainer is not None:
            self._drainer.join()
        for channel in self._channels:
            channel.close()
        self.server.stop()

    def subscribed(self, client_id: int, channel_id: int, on: bool) -> None:
        """Called from the server's thread: a client (un)subscribed to SDK channel
        ``channel_id``."""
        if on and client_id not in self._clients:  # a new client: its messages unheld
            self._clients.add(client_id)
            SendQueues(self.port, push=True).close()
        with self._lock:
            if on:
                self._last_subscription = time.monotonic()
                if self._client_since is None:
                    self._client_since = self._last_subscription
                self._any_subscription.set()
                self._subscribed.add(channel_id)
                self._subscriptions.add((client_id, channel_id))
            else:
                self._subscriptions.discard((client_id, channel_id))


SIOCOUTQNSD = 0x894B
"""Linux ioctl: bytes of a TCP socket's send queue not sent to the peer yet (linux/sockios.h)."""


class SendQueues:
    """The kernel's send queues of the established TCP connections on local ``port``: bytes
    written to a connection and not yet sent to its peer.

    The Foxglove server runs in this process, so its connections are this process's file
    descriptors: each is asked with one ``ioctl`` (``SIOCOUTQNSD``, microseconds). Sent is
    what counts, not acknowledged: on localhost a sent byte is in the client's receive
    buffer already, while its acknowledgement may wait for TCP's delayed-ACK timer (40 ms
    on Linux, for every run's last burst); a closed server's kernel still delivers what it
    has sent. Connections of another process (or where ``/proc/self/fd`` cannot be
    listed) are read from ``/proc/net/tcp`` and ``tcp6``: their ``tx_queue``, which also
    counts the unacknowledged bytes and takes milliseconds of CPU a read on some kernels.
    Use as a context manager (it holds duplicates of the descriptors).
    """

    def __init__(self, port: int, push: bool = False) -> None:
        """``push``: turn Nagle's algorithm off on this process's connections (TCP_NODELAY),
        which sends what it holds back at once: the SDK leaves it on, so a run's last
        small segment waited for the client's delayed ACK (40 ms) before it was sent."""
        self.port = int(port)
        self._own: list[socket.socket] = _own_connections(self.port)
        if push:
            for conn in self._own:
                with contextlib.suppress(OSError):  # closed by its peer meanwhile
                    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def unsent(self) -> int | None:
        """Bytes queued and not sent on the connections (another process's: not acknowledged);
        None where that cannot be read."""
        if self._own:
            import fcntl  # Unix only; there is no /proc/self/fd elsewhere, so no _own either

            total = 0
            for conn in self._own:
                try:
                    buf = fcntl.ioctl(conn.fileno(), SIOCOUTQNSD, b"\0\0\0\0")
                except OSError:
                    continue  # closed by its peer meanwhile: nothing left to send it
                total += int.from_bytes(buf, sys.byteorder, signed=True)
            return total
        return _proc_tx_queue(self.port)

    def close(self) -> None:
        """Close the duplicated descriptors (the server's own stay open)."""
        for conn in self._own:
            conn.close()
        self._own = []

    def __enter__(self) -> SendQueues:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _own_connections(port: int) -> list[socket.socket]:
    """Duplicates of this process's connected TCP sockets whose local port is ``port``."""
    out: list[socket.socket] = []
    seen: set[str] = set()  # socket inodes (a duplicate made here may reuse a listed number)
    try:
        fds = os.listdir("/proc/self/fd")
    except OSError:
        return out
    for name in fds:
        try:
            link = os.readlink(f"/proc/self/fd/{name}")
            if not link.startswith("socket:") or link in seen:
                continue
            seen.add(link)
            conn = socket.socket(fileno=os.dup(int(name)))
        except (OSError, ValueError):
            continue  # gone meanwhile, or not a socket Python knows
        try:
            if (conn.type == socket.SOCK_STREAM and conn.family in (socket.AF_INET, socket.AF_INET6)
                    and conn.getsockname()[1] == port and conn.getpeername()):
                out.append(conn)
                continue
        except OSError:
            pass  # not connected (the listening socket)
        conn.close()
    return out


def client_connected(port: int) -> bool:
    """Whether a TCP client is connected to this process's server on local ``port`` (its
    connections among this process's sockets); False where they cannot be listed."""
    conns = _own_connections(port)
    for conn in conns:
        conn.close()
    return bool(conns)


def _proc_tx_queue(port: int) -> int | None:
    """Σ ``tx_queue`` of the established connections of local ``port`` in ``/proc/net/tcp``
    and ``tcp6``; None where those files cannot be read."""
    total, seen = 0, False
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        seen = True
        for line in lines:
            cols = line.split()
            if len(cols) > 4 and cols[3] == "01" and int(cols[1].rsplit(":", 1)[1], 16) == port:
                total += int(cols[4].split(":")[0], 16)  # ESTABLISHED; tx_queue:rx_queue
    return total if seen else None


def unsent_bytes(port: int) -> int | None:
    """Bytes the kernel holds, not yet sent, on the established TCP connections of local
    ``port`` (:class:`SendQueues`); None where they cannot be read."""
    with SendQueues(port) as queues:
        return queues.unsent()


def runnable_per_cpu() -> float:
    """Processes wanting a CPU, per CPU: the larger of the 1-minute load average and the
    number runnable right now (``/proc/loadavg``'s fourth field, without this process; the
    average lags a load that has just begun by up to a minute); 1.0 where neither is known."""
    cpus = max(1, os.cpu_count() or 1)
    try:
        fields = Path("/proc/loadavg").read_text().split()
        return max(float(fields[0]), int(fields[3].split("/")[0]) - 1) / cpus
    except (OSError, IndexError, ValueError):
        pass
    try:
        return os.getloadavg()[0] / cpus
    except OSError:
        return 1.0


def drain(port: int) -> None:
    """Wait until the clients of the server on ``port`` have been sent what is queued (see
    :data:`DRAIN_QUIET_S`); :data:`LINGER_S` where the queues cannot be read."""
    start = time.monotonic()
    needed = DRAIN_QUIET_S + DRAIN_QUIET_PER_LOAD_S * runnable_per_cpu()
    empty_since: float | None = None
    with SendQueues(port, push=True) as queues:
        while (now := time.monotonic()) - start < DRAIN_MAX_S:
            queued = queues.unsent()
            if queued is None:
                time.sleep(LINGER_S)
                return
            if queued:
                empty_since = None
            elif empty_since is None:
                empty_since = now
            elif now - empty_since >= needed:
                return
            time.sleep(DRAIN_POLL_S)


class _Listener(_ServerListener):
    """Tells the writer when a client subscribes (it replays static messages then)."""

    def __init__(self, writer: _FoxgloveWriter) -> None:
        self._writer = writer

    def on_subscribe(self, client: Any, channel: Any) -> None:
        """A client subscribed to a channel."""
        self._writer.subscribed(int(client.id), int(channel.id), True)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        """A client unsubscribed from a channel (or left)."""
        self._writer.subscribed(int(client.id), int(channel.id), False)


def foxglove_sink(host: str, port: int, wait_for_client_s: float = 0.0) -> McapSink:
    """A :class:`~replay.log.mcap_sink.McapSink` serving the run's MCAP messages to Foxglove
    on ``host:port`` (0: a free port; the bound one is ``sink.path``'s port). Its first
    flush waits up to ``wait_for_client_s`` for a client
    (:meth:`_FoxgloveWriter._wait_for_a_client`)."""
    from replay.log.mcap_sink import McapSink

    writer = _FoxgloveWriter(host, port, wait_for_client_s)
    return McapSink(Path(f"ws://{host}:{writer.port}"), {}, writer=writer)
