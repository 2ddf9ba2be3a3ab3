"""The Foxglove WebSocket server a run is served on (``--serve-foxglove``): the writer
:class:`~replay.log.mcap_sink.McapSink` publishes through (:func:`foxglove_sink`), and,
with ``--wait-for-client``, each channel's messages held until a client takes it.

The server has no authentication: whoever reaches its port sees the run. It listens on
127.0.0.1 unless ``host`` says otherwise.
"""

from __future__ import annotations

import collections
import dataclasses
import socket
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from replay.errors import InputError
from replay.log.send_queues import DRAIN_POLL_S, SendQueues, client_connected, drain

try:  # the Protocol the SDK's server takes; only typing uses it
    from foxglove.websocket import ServerListener as _ServerListener
except ImportError:  # pragma: no cover - foxglove-sdk is a dependency
    _ServerListener = object  # type: ignore[misc,assignment]

if TYPE_CHECKING:
    from replay.log.mcap_sink import McapSink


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
