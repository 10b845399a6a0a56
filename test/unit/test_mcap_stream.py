"""The front-to-back MCAP reader: every whole message of a cut-off file, any chunk compression."""

from __future__ import annotations

import io
import random
from pathlib import Path

import pytest
from mcap.writer import CompressionType, Writer

from stgnit_ros.bags.mcap_stream import read_mcap_stream


def mcap_bytes(compression: CompressionType, chunk_size: int, chunked: bool = True,
               n: int = 300) -> tuple[bytes, list[tuple[str, int, bytes]]]:
    """An MCAP file of ``n`` messages on two channels (random payloads of varying size, so compression leaves the
    data section most of the file), and the messages written."""
    rng = random.Random(0)
    buf = io.BytesIO()
    writer = Writer(buf, chunk_size=chunk_size, compression=compression, use_chunking=chunked)
    writer.start(profile="ros2", library="test")
    schema = writer.register_schema("pkg/msg/A", "ros2msg", b"int32 a")
    chans = {topic: writer.register_channel(topic, "cdr", schema) for topic in ("/a", "/b")}
    written = []
    for k in range(n):
        topic = "/a" if k % 3 else "/b"
        data = rng.randbytes(20 + (k * 37) % 200)
        writer.add_message(chans[topic], log_time=1_000 + k, data=data, publish_time=1_000 + k)
        written.append((topic, 1_000 + k, data))
    writer.finish()
    return buf.getvalue(), written


@pytest.mark.parametrize(("compression", "chunk_size", "chunked", "n"), [
    (CompressionType.NONE, 10**7, True, 300),   # one big chunk, as rosbags writes the bundled bags
    (CompressionType.ZSTD, 4096, True, 300),
    (CompressionType.LZ4, 4096, True, 300),
    (CompressionType.ZSTD, 10**7, True, 4000),  # one compressed chunk of several zstd blocks: read block by block
    (CompressionType.LZ4, 10**7, True, 4000),
    (CompressionType.NONE, 0, False, 300),      # no chunks: messages at top level
])
def test_every_cut_reads_a_prefix_of_whole_messages(tmp_path: Path, compression: CompressionType, chunk_size: int,
                                                    chunked: bool, n: int) -> None:
    """Cut anywhere, the reader returns exactly the first k written messages (nothing torn, nothing out of order),
    k growing with the cut; the whole file reads complete. Catches a reader that stops at the first cut chunk
    (nothing from a one-chunk bag), returns a torn last message, or mis-parses records."""
    raw, written = mcap_bytes(compression, chunk_size, chunked, n)
    whole = tmp_path / "whole.mcap"
    whole.write_bytes(raw)
    full = read_mcap_stream(whole)
    assert full.complete and full.problem == "" and full.topics == {"/a": "pkg/msg/A", "/b": "pkg/msg/A"}
    assert [(m.topic, m.log_time_ns, m.data) for m in full.messages] == written
    counts = []
    for share in (0.1, 0.25, 0.5, 0.75, 0.9, 0.99):
        cut = tmp_path / f"cut{share}.mcap"
        cut.write_bytes(raw[: int(len(raw) * share)])
        got = read_mcap_stream(cut)
        assert not got.complete or len(got.messages) == len(written)  # a cut in the summary section loses no message
        assert got.complete or got.problem
        assert [(m.topic, m.log_time_ns, m.data) for m in got.messages] == written[: len(got.messages)]
        counts.append(len(got.messages))
    assert counts == sorted(counts) and counts[2] > 0 and counts[-1] > 0.8 * len(written)


def test_not_an_mcap_and_damage_are_said(tmp_path: Path) -> None:
    """A file without the MCAP magic reads nothing and says why; bytes overwritten after some records stop the read
    there, keeping what came before (catches a crash on damage)."""
    (tmp_path / "x.mcap").write_bytes(b"hello world, not mcap")
    got = read_mcap_stream(tmp_path / "x.mcap")
    assert got.messages == [] and "not an MCAP file" in got.problem
    raw, written = mcap_bytes(CompressionType.NONE, 0, chunked=False, n=50)
    damaged = bytearray(raw)
    record = raw.index(written[25][2]) - 22 - 9  # the 26th message record's opcode (before its 22-byte header)
    damaged[record] = 0xFF
    (tmp_path / "d.mcap").write_bytes(bytes(damaged))
    got = read_mcap_stream(tmp_path / "d.mcap")
    assert not got.complete and "opcode 0xff" in got.problem and len(got.messages) == 25
    assert [(m.topic, m.log_time_ns) for m in got.messages] == [(t, lt) for t, lt, _ in written[: len(got.messages)]]
