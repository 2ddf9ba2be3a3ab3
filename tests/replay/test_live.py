"""Live viewing: ``--live --connect URL`` and ``--serve-foxglove`` stream a run while it
is written, to real servers and clients on localhost, and never change the files.

* a Rerun gRPC server (the pinned ``rerun`` CLI, headless: ``--serve-grpc --save``)
  receives the run's rows during the run, the same content as the run's ``.rrd``;
* a Foxglove WebSocket client (``websockets`` speaking the Foxglove WebSocket protocol:
  advertise, subscribe, message data) receives the run's channels and messages
  during the run, byte-identical to the ``.mcap``'s;
* with either, the ``.mcap`` bytes are those of a run without them and the
  ``.rrd`` content compares equal.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from replay.log import read_episode
from tests.logcheck import rerun_cli
from tests.replay.test_log_roundtrip import same

HANDOVER = str(Path(sys.executable).parent / "handover")
RUN = ["simulate", "scripted:low", "--estimates", "scripted"]
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
"""The Foxglove WebSocket protocol's names: the SDK (0.30) speaks ``foxglove.sdk.v1``, the
renamed ``foxglove.websocket.v1`` (same messages: advertise, subscribe, message data)."""
ENV = {**os.environ, "RERUN_ANALYTICS": "0"}
ENV.pop("DISPLAY", None)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _simulate(out: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen([HANDOVER, *RUN, "--out", str(out), *extra], env=ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip


def _mcap_messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    with open(path, "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages(log_time_order=False):
            out[channel.topic].append((message.log_time, message.data))
    return out


def _assert_same_content(a: Path, b: Path, streamed: bool = False) -> None:
    """Same rows in ``a`` and ``b`` (``streamed``: ``a`` was saved by a gRPC server, which
    writes no footer)."""
    ea = read_episode(a, include_heavy=True, allow_truncated=streamed)
    eb = read_episode(b, include_heavy=True)
    assert ea.metadata == eb.metadata
    assert ea.channels.keys() == eb.channels.keys()
    for path, ca in ea.channels.items():
        cb = eb.channels[path]
        assert ca.entity == cb.entity, path
        assert same(ca.frames, cb.frames) and same(ca.times_ns, cb.times_ns), path
        assert same(ca.values, cb.values), path


@pytest.fixture(scope="module")
def baseline(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run without any live sink."""
    out = tmp_path_factory.mktemp("plain")
    proc = _simulate(out)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return out


def _rerun_server(port: int, saved: Path) -> subprocess.Popen[bytes]:
    """A headless Rerun gRPC server on localhost saving what it receives, once it listens;
    in a process group of its own (the ``rerun`` script runs the viewer binary as a child:
    killing the script alone left the server running)."""
    server = subprocess.Popen([rerun_cli(), "--serve-grpc", "--port", str(port), "--bind",
                               "127.0.0.1", "--save", str(saved)], env=ENV,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 30
    while True:  # wait until the server listens
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return server
        assert time.monotonic() < deadline and server.poll() is None, "no gRPC server"
        time.sleep(0.1)


def _stop(server: subprocess.Popen[bytes], sig: int = signal.SIGINT) -> None:
    """Stop a :func:`_rerun_server` (its whole process group): ``sig``, then SIGKILL."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(server.pid, sig)
    try:
        server.wait(timeout=30)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(server.pid, signal.SIGKILL)
        server.wait()


def test_rerun_grpc_server_receives_the_run_while_it_is_written(
        tmp_path: Path, baseline: Path) -> None:  # fmt: skip
    port, saved = _free_port(), tmp_path / "received.rrd"
    server = _rerun_server(port, saved)
    try:
        header_size = saved.stat().st_size if saved.exists() else 0
        run = _simulate(tmp_path / "live", "--connect", f"rerun+http://127.0.0.1:{port}/proxy")
        grew_during_run = False
        while run.poll() is None:
            if saved.exists() and saved.stat().st_size > header_size + 1000:
                grew_during_run = True
            time.sleep(0.05)
        _, err = run.communicate()
        assert run.returncode == 0, err
        assert "live: streaming to Rerun" in err
        assert grew_during_run, "the gRPC server received nothing while the run was going on"
    finally:
        _stop(server)
    _assert_same_content(saved, tmp_path / "live" / "run.rrd", streamed=True)  # the viewer's
    assert (tmp_path / "live" / "run.mcap").read_bytes() == (baseline / "run.mcap").read_bytes()
    _assert_same_content(tmp_path / "live" / "run.rrd", baseline / "run.rrd")


def _unknown_channel(doc: dict[str, Any], channels: dict[int, Any]) -> Any:
    """The advertised channel a server's status message says it did not know when the
    client subscribed (foxglove-sdk 0.30 can answer a subscription sent right after the
    advertisement so): a client subscribes to it again. None for any other message."""
    prefix = "Unknown channel ID: "
    if doc.get("op") == "status" and str(doc.get("message", "")).startswith(prefix):
        return channels.get(int(doc["message"][len(prefix):]))
    return None


async def _foxglove_client(port: int, run: subprocess.Popen[str] | None = None, *,
                           topics: set[str] | None = None, late_s: float = 0.0,
                           stop: threading.Event | None = None,
                           received: dict[str, list[tuple[int, bytes]]] | None = None,
                           ) -> dict[str, Any]:  # fmt: skip
    """A Foxglove WebSocket client: on each advertise it subscribes to the channels whose
    topic is in ``topics`` (None: every channel), ``late_s`` late after its first
    subscription, and again to a channel the server called unknown (:func:`_unknown_channel`);
    it collects (log time, payload) per topic into ``received`` (as they come) and the other
    text messages, until the server closes or ``stop`` is set. ``during_run``: messages
    received while the process ``run`` was still running."""
    import websockets

    channels: dict[int, dict[str, Any]] = {}
    topic_of_sub: dict[int, str] = {}
    got: dict[str, list[tuple[int, bytes]]] = defaultdict(list) if received is None else received
    during_run = 0
    others: list[dict[str, Any]] = []
    async with websockets.connect(f"ws://127.0.0.1:{port}", max_size=None,
                                  subprotocols=SUBPROTOCOLS) as ws:  # fmt: skip
        assert ws.subprotocol in SUBPROTOCOLS
        idle_since = time.monotonic()
        while stop is None or not stop.is_set():
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=0.1)
            except TimeoutError:
                if time.monotonic() - idle_since > 120:
                    break
                continue
            except websockets.ConnectionClosed:
                break
            idle_since = time.monotonic()
            if isinstance(msg, bytes):
                if msg[0] == 0x01:  # message data: opcode, subscription id, log time, payload
                    sub_id, t_ns = struct.unpack_from("<IQ", msg, 1)
                    got.setdefault(topic_of_sub[sub_id], []).append((t_ns, bytes(msg[13:])))
                    during_run += run is not None and run.poll() is None
                continue
            doc = json.loads(msg)
            if doc["op"] != "advertise":
                others.append(doc)
            if (retry := _unknown_channel(doc, channels)) is not None:
                doc = {"op": "advertise", "channels": [retry]}
            if doc["op"] != "advertise":
                continue
            channels.update({ch["id"]: ch for ch in doc["channels"]})
            subs = []
            for ch in doc["channels"]:
                if topics is None or ch["topic"] in topics:
                    topic_of_sub[len(topic_of_sub) + 1] = ch["topic"]
                    subs.append({"id": len(topic_of_sub), "channelId": ch["id"]})
            if not subs:
                continue
            if len(topic_of_sub) > len(subs):  # not the first subscription
                await asyncio.sleep(late_s)
            try:
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            except websockets.ConnectionClosed:
                break
    return {"channels": channels, "received": got, "during_run": during_run,
            "others": others}


def test_foxglove_client_receives_the_run_while_it_is_written(
        tmp_path: Path, baseline: Path) -> None:  # fmt: skip
    run = _simulate(tmp_path / "live", "--serve-foxglove", "0", "--wait-for-client", "60")
    assert run.stderr is not None
    port = None
    for line in run.stderr:  # the server says where it listens before the run starts
        if "Foxglove WebSocket server on ws://127.0.0.1:" in line:
            port = int(line.split("ws://127.0.0.1:")[1].split()[0])
            break
    assert port is not None, "no Foxglove server address printed"
    rest: list[str] = []
    drain = threading.Thread(target=lambda: rest.extend(run.stderr or ()), daemon=True)
    drain.start()
    got = asyncio.run(_foxglove_client(port, run))
    assert run.wait(timeout=300) == 0, "".join(rest)
    file = _mcap_messages(tmp_path / "live" / "run.mcap")
    channels, received = got["channels"], got["received"]
    assert isinstance(channels, dict) and isinstance(received, dict)
    advertised = {ch["topic"]: ch for ch in channels.values()}
    assert set(advertised) == set(file)  # every channel of the file, and no other
    joints = advertised["/robot/joints"]
    assert joints["encoding"] == "json" and joints["schemaName"] == "handover.Vector"
    links = advertised["/world/sim/robot/links"]
    assert links["encoding"] == "protobuf" and links["schemaName"] == "foxglove.FrameTransforms"
    # messages arrive while the run goes on (a loaded machine may delay reading the rest)
    assert got["during_run"] > 0, "nothing arrived while the run was going on"
    for topic, messages in received.items():  # each message is one of the file's, bytes and all
        assert set(messages) <= set(file[topic]), topic
    # every channel's messages wait for the client's subscription
    # (replay.log.foxglove_server.HOLD_S): none is lost, also of channels advertised
    # mid-run, and not the run's end either
    for topic, messages in file.items():
        assert set(received[topic]) == set(messages), f"{topic}: messages lost"
    assert (tmp_path / "live" / "run.mcap").read_bytes() == (baseline / "run.mcap").read_bytes()
    _assert_same_content(tmp_path / "live" / "run.rrd", baseline / "run.rrd")


def test_live_refuses_bad_options(tmp_path: Path) -> None:
    bad = subprocess.run([HANDOVER, *RUN, "--out", str(tmp_path / "a"), "--connect",
                          "http://x:1"], env=ENV, capture_output=True, text=True)  # fmt: skip
    assert bad.returncode == 2 and "rerun+http://HOST:PORT/proxy" in bad.stderr
    assert "Traceback" not in bad.stderr and bad.stderr.count("error:") == 1, bad.stderr
    spawn = subprocess.run([HANDOVER, *RUN, "--out", str(tmp_path / "b"), "--live"], env=ENV,
                           capture_output=True, text=True)  # fmt: skip
    assert spawn.returncode == 2 and "no display" in spawn.stderr, spawn.stderr
    assert not list((tmp_path / "b").glob("run.*")), "a refused live option left files"


def test_a_viewer_that_does_not_answer_is_refused_before_the_run(tmp_path: Path) -> None:
    port = _free_port()  # nothing listens there
    run = subprocess.run([HANDOVER, *RUN, "--out", str(tmp_path / "a"), "--connect",
                          f"rerun+http://127.0.0.1:{port}/proxy"], env=ENV,
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert run.returncode == 2 and "no Rerun viewer answers at 127.0.0.1:" in run.stderr
    assert "Traceback" not in run.stderr and run.stderr.count("error:") == 1, run.stderr
    assert not list((tmp_path / "a").glob("run.*")), "a refused live option left files"


def test_a_viewer_that_goes_away_does_not_stop_the_run(tmp_path: Path, baseline: Path) -> None:
    """The viewer is killed while the run streams to it: one warning, the run finishes and
    its files are those of a run without --live."""
    port = _free_port()
    server = _rerun_server(port, tmp_path / "received.rrd")
    run = _simulate(tmp_path / "live", "--connect", f"rerun+http://127.0.0.1:{port}/proxy")
    assert run.stderr is not None
    first = []
    for line in run.stderr:  # the run says when it streams to the viewer: kill it then
        first.append(line)
        if line.startswith("live: streaming to Rerun"):
            break
    time.sleep(0.3)  # a few rows on their way
    _stop(server, signal.SIGKILL)  # the whole viewer, not only the `rerun` script
    _, rest = run.communicate(timeout=300)
    err = "".join(first) + rest
    assert run.returncode == 0, err
    assert "Traceback" not in err, err
    assert (tmp_path / "live" / "run.mcap").read_bytes() == (baseline / "run.mcap").read_bytes()
    _assert_same_content(tmp_path / "live" / "run.rrd", baseline / "run.rrd")


def test_keypoint_labels_are_off_by_default(tmp_path: Path) -> None:
    """The viewer at a glance: 21 names per hand are shown on hover, not drawn."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    from replay import schema
    from replay.log import RunLog

    with RunLog(tmp_path, recording_id="labels", formats=("rrd",)) as log:
        hand3d = schema.entity(schema.HAND_KEYPOINTS, side="left")
        hand2d = schema.entity(schema.HAND_KEYPOINTS_2D, view="view1", side="left")
        log.log(hand3d, [[0.0, 0.0, 0.0]] * 21, frame=0)
        log.log(hand2d, [[1.0, 2.0, 0.9]] * 21, frame=0)
    shown: dict[str, list[object]] = {}
    for chunk in RrdReader(tmp_path / "run.rrd").stream():
        rb = chunk.to_record_batch()
        for name, col in zip(rb.schema.names, rb.columns, strict=True):
            if name.endswith(":show_labels") and chunk.is_static:
                values = pa.array(col).flatten().to_pylist()
                shown[chunk.entity_path.lstrip("/")] = values
    assert shown == {hand3d.path: [False], hand2d.path: [False]}


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads Linux's /proc/net/tcp")
def test_unsent_bytes_sees_a_client_that_has_not_read_yet() -> None:
    """The Foxglove server's drain (``replay.log.send_queues.drain``) watches the kernel's send
    queue of its port: data a client has not taken in counts until it reads it. The
    server's sockets are this process's: read with an ioctl each (not sent yet); another
    process's are read from /proc/net/tcp (not acknowledged yet: at least as much)."""
    from replay.log.send_queues import _proc_tx_queue, drain, unsent_bytes

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        with socket.socket() as client:
            client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            client.connect(("127.0.0.1", port))
            conn, _ = server.accept()
            with conn:
                conn.setblocking(False)
                sent = 0
                try:
                    while sent < 8 << 20:
                        sent += conn.send(b"x" * 65536)
                except BlockingIOError:
                    pass  # the client's window and the server's buffer are full
                assert (unsent_bytes(port) or 0) > 0
                assert (_proc_tx_queue(port) or 0) >= (unsent_bytes(port) or 0)  # + unacked
                got = 0
                client.settimeout(5)
                while got < sent:
                    got += len(client.recv(1 << 20))
                t0 = time.monotonic()
                drain(port)  # returns once the queue stays empty, well before its cap
                assert unsent_bytes(port) == 0
                assert time.monotonic() - t0 < 0.5


def _picky_client(port: int, topics: set[str] | None, stop: threading.Event,
                  received: dict[str, list[tuple[int, bytes]]], late_s: float = 0.0) -> None:
    """:func:`_foxglove_client` in a thread of its own (the writer runs in the test's)."""
    asyncio.run(_foxglove_client(port, topics=topics, late_s=late_s, stop=stop,
                                 received=received))  # fmt: skip


def _writer_with_a_client(topics: set[str] | None,
                          received: dict[str, list[tuple[int, bytes]]],
                          late_s: float = 0.0) -> tuple[Any, threading.Event, threading.Thread]:
    """A ``--wait-for-client`` Foxglove writer with channel ``/first`` and a
    :func:`_picky_client` subscribed to it."""
    from replay.log.foxglove_server import _FoxgloveWriter

    writer = _FoxgloveWriter("127.0.0.1", 0, wait_for_client_s=30.0)
    stop = threading.Event()
    client = threading.Thread(target=_picky_client,
                              args=(writer.port, topics, stop, received, late_s))  # fmt: skip
    schema = writer.register_schema("handover.Vector", "jsonschema", b"{}")
    writer.register_channel("/first", "json", schema, {})
    client.start()
    writer.end_chunk(None)  # the run's first flush: waits for the client
    assert writer._any_subscription.wait(20), "the client never subscribed"
    return writer, stop, client


def test_a_new_channel_does_not_hold_the_run_and_a_late_client_misses_none_of_it() -> None:
    """``--wait-for-client``: a channel advertised mid-run holds its messages, not the run,
    until the client subscribes to it (here 0.5 s late), then sends them all, in order."""
    received: dict[str, list[tuple[int, bytes]]] = {}
    writer, stop, client = _writer_with_a_client(None, received, late_s=0.5)
    try:
        t0 = time.monotonic()
        index = writer.register_channel("/second", "json", 1, {})
        sent = [json.dumps({"i": i}).encode() for i in range(200)]
        for i, data in enumerate(sent):
            writer.add_message_fast(index, (i + 1) * 1000, data, i)
        writer.end_chunk(None)
        assert time.monotonic() - t0 < 0.3  # the run was not held
        deadline = time.monotonic() + 20
        while len(received.get("/second", [])) < len(sent) and time.monotonic() < deadline:
            writer.end_chunk(None)  # later flushes release the channel once it is taken
            time.sleep(0.01)
        assert [p for _, p in received.get("/second", [])] == sent
    finally:
        writer.finish()
        stop.set()
        client.join(timeout=10)


def test_a_client_that_takes_none_of_the_first_channels_does_not_hold_the_run() -> None:
    """``--wait-for-client`` lets the run start once a client has been connected
    :data:`~replay.log.foxglove_server.CONNECT_GRACE_S` without subscribing: the Foxglove app takes
    only its panels' topics, maybe none of the first ones (before, the first flush waited
    the whole --wait-for-client for it); what it takes later reaches it whole."""
    from replay.log.foxglove_server import _FoxgloveWriter

    writer = _FoxgloveWriter("127.0.0.1", 0, wait_for_client_s=30.0)
    stop = threading.Event()
    received: dict[str, list[tuple[int, bytes]]] = {}
    client = threading.Thread(target=_picky_client,
                              args=(writer.port, {"/later"}, stop, received))  # fmt: skip
    try:
        schema = writer.register_schema("handover.Vector", "jsonschema", b"{}")
        writer.register_channel("/first", "json", schema, {})
        client.start()
        t0 = time.monotonic()
        writer.end_chunk(None)  # the first flush: a client connected is enough
        assert time.monotonic() - t0 < 10, "the first flush waited for a subscription"
        assert writer._held is not None  # a client is there: channels are held for it
        later = writer.register_channel("/later", "json", schema, {})
        sent = [json.dumps({"i": i}).encode() for i in range(50)]
        for i, data in enumerate(sent):
            writer.add_message_fast(later, (i + 1) * 1000, data, i)
        deadline = time.monotonic() + 20
        while len(received.get("/later", [])) < len(sent) and time.monotonic() < deadline:
            writer.end_chunk(None)
            time.sleep(0.01)
        assert [p for _, p in received.get("/later", [])] == sent
        assert "/first" not in received
    finally:
        writer.finish()
        stop.set()
        client.join(timeout=10)


def test_a_channel_no_client_takes_is_let_go(monkeypatch: pytest.MonkeyPatch) -> None:
    """A client that picks its topics (the Foxglove app's panels) and never takes a channel
    holds neither the run nor, after :data:`~replay.log.foxglove_server.HOLD_S`, that channel's
    messages; the end of the run waits for it at most about
    :data:`~replay.log.foxglove_server.CLOSE_HOLD_S`."""
    import replay.log.foxglove_server as server
    from replay.log.send_queues import DRAIN_MAX_S

    monkeypatch.setattr(server, "HOLD_S", 0.3)
    received: dict[str, list[tuple[int, bytes]]] = {}
    writer, stop, client = _writer_with_a_client({"/first"}, received)
    try:
        t0 = time.monotonic()
        index = writer.register_channel("/second", "json", 1, {})
        writer.add_message_fast(index, 1000, b"{}", 0)
        assert time.monotonic() - t0 < 0.3
        assert writer._held is not None and writer._held[index].messages
        time.sleep(0.4)
        writer.end_chunk(None)
        assert index not in writer._held  # let go: its messages go on live, to nobody
        late = writer.register_channel("/third", "json", 1, {})
        writer.add_message_fast(late, 2000, b"{}", 1)
        t0 = time.monotonic()
        writer.finish()  # /third is still held: the end waits for it a little
        assert time.monotonic() - t0 < server.CLOSE_HOLD_S + DRAIN_MAX_S + 1.0
        assert not writer._held
        assert "/second" not in received and "/third" not in received
    finally:
        stop.set()
        client.join(timeout=10)
