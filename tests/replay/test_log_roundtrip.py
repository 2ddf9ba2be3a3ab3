"""Both formats read back exactly what was logged, for every Kind; and agree with each other.

The episode is written by :func:`tests.logcheck.write_sample_log` (real AV1
packets, real JPEGs); every file passes ``rerun rrd verify`` / ``rerun mcap
check`` plus an independent decode of every MCAP channel.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import rerun as rr

from replay import schema
from replay.log import read_episode
from tests.logcheck import check_mcap, verify_rrd, write_sample_log

rr.set_strict_mode(True)


def same(a: object, b: object) -> bool:
    """Exact equality through arrays, lists and dataclasses (NaN equals NaN)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a_, b_ = np.asarray(a), np.asarray(b)
        return a_.shape == b_.shape and np.array_equal(a_, b_, equal_nan=True)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b):
        return type(a) is type(b) and all(
            same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    return a == b


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, dict[str, list]]:
    out = tmp_path_factory.mktemp("log")
    logged = write_sample_log(out)
    verify_rrd(out / "run.rrd")
    check_mcap(out / "run.mcap", strict_order=True)
    return out, logged


def test_sample_covers_every_kind(sample) -> None:
    _, logged = sample
    kinds = set()
    for path in logged:
        try:
            kinds.add(schema.by_path(path).kind)
        except KeyError:
            kinds.add(schema.Kind.RECORD)
    assert kinds == set(schema.Kind)


@pytest.mark.parametrize("fmt", ["rrd", "mcap"])
def test_reads_back_what_was_logged(sample, fmt: str) -> None:
    out, logged = sample
    ep = read_episode(out / f"run.{fmt}", include_heavy=True)
    assert ep.format == fmt and not ep.truncated
    for path, rows in logged.items():
        ch = ep.require(path)
        frames = np.array([r[0] for r in rows])
        times = np.array([r[1] for r in rows])
        order = np.argsort(times, kind="stable")
        assert np.array_equal(ch.frames, frames[order]), path
        assert np.array_equal(ch.times_ns, times[order]), path
        expected = [rows[i][2] for i in order]
        if isinstance(ch.values, np.ndarray):
            expected = np.stack([np.asarray(v, dtype=np.float64) for v in expected])
            assert ch.values.dtype == np.float64
        assert same(ch.values, expected), path
    assert ep.channels["world/cameras/view1/video"].info == {"codec": "av1"}
    assert ep.metadata["seed"] == 0 and ep.metadata["config"] == {"solver_iterations": 50}
    assert ep.metadata["recording_id"] == "C1/s0_fi3_fu2_b0_l0"
    assert ep.metadata["schema_version"] == schema.SCHEMA_VERSION
    # only what was logged (plus meta/run) is there
    assert set(ep.channels) == set(logged) | {schema.META_RUN.path}


def test_formats_agree(sample) -> None:
    out, _ = sample
    a = read_episode(out / "run.rrd", include_heavy=True)
    b = read_episode(out / "run.mcap", include_heavy=True)
    assert a.metadata == b.metadata
    assert a.channels.keys() == b.channels.keys()
    for path in a.channels:
        ca, cb = a.channels[path], b.channels[path]
        assert ca.entity == cb.entity, path
        assert same(ca.frames, cb.frames) and same(ca.times_ns, cb.times_ns), path
        assert same(ca.values, cb.values), path
        assert ca.info == cb.info, path


@pytest.mark.parametrize("fmt", ["rrd", "mcap"])
def test_heavy_entities_only_on_request(sample, fmt: str) -> None:
    out, _ = sample
    ep = read_episode(out / f"run.{fmt}")
    assert "world/cameras/view1/video" not in ep and "world/cameras/view2/image" not in ep
    assert "robot/joints" in ep
    some = read_episode(out / f"run.{fmt}", entities=["robot/joints", schema.SCORES])
    assert set(some.channels) == {"robot/joints", "scores"}
    assert some.metadata["run_id"] == "run"
    video = read_episode(out / f"run.{fmt}", entities=["world/cameras/view1/video"])
    assert len(video.channels["world/cameras/view1/video"]) == 12


def test_video_packets_decode(sample) -> None:
    """The AV1 samples read back from the .rrd decode to frames with dav1d."""
    import av

    out, _ = sample
    ep = read_episode(out / "run.rrd", entities=["world/cameras/view1/video"])
    dec = av.CodecContext.create("libdav1d", "r")
    n = 0
    for packet in ep.channels["world/cameras/view1/video"].values:
        n += len(dec.decode(av.Packet(packet)))
    n += len(dec.decode(None))
    assert n == 12


def test_require_names_missing_entity(sample) -> None:
    from replay.errors import InputError

    out, _ = sample
    ep = read_episode(out / "run.mcap", entities=["robot/joints"])
    with pytest.raises(InputError, match=r"run.mcap: entity sim/delivery is missing.*delivery"):
        ep.require("sim/delivery", "delivery score")


def test_channel_helpers(sample) -> None:
    out, logged = sample
    ep = read_episode(out / "run.rrd")
    links = ep.channels["world/sim/robot/links"]
    assert isinstance(links.values, list)
    stacked = links.stacked()
    assert stacked.shape == (len(links), 15, 7) and stacked.dtype == np.float64
    assert same(links.last(), logged["world/sim/robot/links"][-1][2])
    assert ep.get("nope") is None and "robot/joints" in ep and "nope" not in ep
    assert ep.require(schema.ROBOT_JOINTS).kind is schema.Kind.VECTOR
    shapes = ep.channels["world/perception/container/pose/shape"]
    from replay.errors import InputError

    with pytest.raises(InputError, match="different shapes"):
        shapes.stacked()


def test_mcap_vector_numbers_and_exact_hex_agree(sample) -> None:
    """Every VECTOR message carries its row twice: JSON numbers (for Foxglove and any JSON
    tool) and the exact float64 hex the reader uses; an independent decode finds them equal."""
    import json

    from mcap.reader import make_reader

    from replay.log.keys import ENTITY_KEY, EXACT_HEX_KEY

    out, _ = sample
    n = 0
    with (out / "run.mcap").open("rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages():
            entity = json.loads(channel.metadata.get(ENTITY_KEY, "{}"))
            if entity.get("kind") != "vector":
                continue
            assert message.data.startswith(b'{"' + EXACT_HEX_KEY.encode() + b'":"'), channel.topic
            obj = json.loads(message.data)
            exact = np.frombuffer(bytes.fromhex(obj[EXACT_HEX_KEY]), dtype="<f8")
            numbers = [obj[f] for f in entity["fields"]] if entity["fields"] else obj["values"]
            assert same(exact, np.array(numbers, dtype=np.float64)), channel.topic
            n += 1
    assert n > 100


def test_mcap_vectors_without_exact_hex_read_the_same(sample, tmp_path) -> None:
    """A file whose VECTOR messages hold only the JSON numbers (as written before the hex
    was added) reads back to the same values through the JSON path."""
    import re

    from mcap.reader import make_reader
    from mcap.writer import Writer

    from replay.log.keys import EXACT_HEX_KEY

    out, _ = sample
    plain = tmp_path / "plain.mcap"
    strip = re.compile(rb'^\{"' + EXACT_HEX_KEY.encode() + rb'":"[0-9a-f]*",')
    stripped = 0
    with (out / "run.mcap").open("rb") as src, plain.open("wb") as dst:
        reader = make_reader(src)
        writer = Writer(dst)
        writer.start()
        for meta in reader.iter_metadata():
            writer.add_metadata(meta.name, meta.metadata)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema_, channel, message in reader.iter_messages(log_time_order=False):
            assert schema_ is not None
            if schema_.id not in schemas:
                schemas[schema_.id] = writer.register_schema(schema_.name, schema_.encoding,
                                                             schema_.data)  # fmt: skip
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema_.id],
                    channel.metadata)  # fmt: skip
            data, k = strip.subn(b"{", message.data)
            stripped += k
            writer.add_message(channels[channel.id], message.log_time, data,
                               message.publish_time, message.sequence)  # fmt: skip
        writer.finish()
    assert stripped > 100
    a = read_episode(out / "run.mcap")
    b = read_episode(plain)
    assert a.channels.keys() == b.channels.keys()
    for path in a.channels:
        ca, cb = a.channels[path], b.channels[path]
        assert same(ca.times_ns, cb.times_ns) and same(ca.values, cb.values), path
