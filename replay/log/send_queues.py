"""The kernel's send queues of a local TCP server's connections: how the Foxglove server
knows its clients have been sent what is queued before it stops (:func:`drain`), and
whether a client is connected at all (:func:`client_connected`)."""

from __future__ import annotations

import contextlib
import os
import socket
import sys
import time
from pathlib import Path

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
