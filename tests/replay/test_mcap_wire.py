"""The private mcap internals of :class:`replay.log.mcap_wire.FastWriter` fail loudly when
the library changes, and write exactly what the public writer writes."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from replay.log import mcap_wire
from replay.log.mcap_wire import FastWriter, check_mcap_internals


def test_installed_mcap_is_the_verified_one() -> None:
    check_mcap_internals()  # what importing the module did; raises when mcap changed


def test_another_mcap_version_is_refused_by_name() -> None:
    with pytest.raises(RuntimeError, match=r"mcap 1\.7\.0 is installed .* mcap 1\.6\.0.*"
                                           r"mcap==1\.6\.0"):
        check_mcap_internals(installed="1.7.0")


def test_a_missing_private_attribute_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    class Changed(Writer):
        def __init__(self, *args: Any, **kw: Any) -> None:
            super().__init__(*args, **kw)
            del self._Writer__chunk_size  # type: ignore[attr-defined]

    monkeypatch.setattr(mcap_wire, "Writer", Changed)
    with pytest.raises(RuntimeError, match="Writer lacks _Writer__chunk_size"):
        check_mcap_internals()


def _messages() -> list[tuple[int, int, bytes]]:
    rng = np.random.default_rng(4)
    out = []
    for i in range(400):  # two channels, times not monotonic across them, sizes vary
        channel = 1 + i % 2
        t_ns = 1_000 * i + (0 if channel == 1 else -500)
        out.append((channel, max(t_ns, 0), rng.bytes(int(rng.integers(0, 300)))))
    return out


def _write(fast: bool, compression: CompressionType) -> bytes:
    buf = io.BytesIO()
    cls = FastWriter if fast else Writer
    writer = cls(buf, chunk_size=16_000, compression=compression, enable_data_crcs=True)
    writer.start(profile="", library="test")
    schema = writer.register_schema("s", "jsonschema", b"{}")
    for topic in ("/a", "/b"):
        writer.register_channel(topic, "json", schema, {"k": topic})
    sequence = {1: 0, 2: 0}
    for n, (channel, t_ns, data) in enumerate(_messages()):
        if fast:
            assert isinstance(writer, FastWriter)
            writer.add_message_fast(channel, t_ns, data, sequence[channel])
        else:
            writer.add_message(channel, t_ns, data, t_ns, sequence[channel])
        sequence[channel] += 1
        if n % 97 == 96:  # a flush mark between the automatic chunk-size cuts
            if fast:
                assert isinstance(writer, FastWriter)
                writer.end_chunk(compression)
            else:
                writer.flush()  # type: ignore[no-untyped-call]
    writer.finish()  # type: ignore[no-untyped-call]
    return buf.getvalue()


@pytest.mark.parametrize("compression", [CompressionType.NONE, CompressionType.LZ4])
def test_fast_writer_bytes_equal_the_public_writers(compression: CompressionType) -> None:
    fast, public = _write(True, compression), _write(False, compression)
    assert fast == public
    reader = make_reader(io.BytesIO(fast), validate_crcs=True)
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 400 and len(summary.chunk_indexes) > 5
    got = [(c.id, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=False)]
    assert sorted(got) == sorted(_messages())


def test_end_chunk_compresses_that_chunk_only() -> None:
    buf = io.BytesIO()
    writer = FastWriter(buf, chunk_size=1 << 20, compression=CompressionType.ZSTD)
    writer.start(profile="", library="test")
    channel = writer.register_channel("/a", "json", writer.register_schema("s", "jsonschema",
                                                                           b"{}"))  # fmt: skip
    for compression in (CompressionType.LZ4, CompressionType.NONE, CompressionType.LZ4):
        writer.add_message_fast(channel, 0, b"x" * 1000, 0)
        writer.end_chunk(compression)
    writer.finish()  # type: ignore[no-untyped-call]
    summary = make_reader(io.BytesIO(buf.getvalue())).get_summary()
    assert summary is not None
    assert [c.compression for c in summary.chunk_indexes] == ["lz4", "", "lz4"]
