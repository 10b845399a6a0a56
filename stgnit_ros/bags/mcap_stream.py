"""Read a cut-off or summary-less MCAP file front to back, up to its last whole message.

A recording stopped by a crash or power loss ends without its summary and footer,
often inside a chunk; readers that start from the footer (rosbags) refuse it. This
reader walks the records from the start: schemas, channels and messages at top level
and inside chunks (uncompressed, zstd or lz4), and keeps every message whose record
is complete. A chunk cut off part-way is decompressed as far as its bytes go (a
compressed one up to its last whole zstd or lz4 block) and its whole records are kept.
It stops at the data section's end, at the first record that does not fit the file,
or at bytes that are not an MCAP record, and says which.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _DATA_END = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x0F
#: Record opcodes of the MCAP specification (anything else is damage).
_KNOWN_OPCODES = frozenset(range(0x01, 0x10))


@dataclass
class RawMessage:
    """One whole message record: topic, schema name (``pkg/msg/Name``), log time, serialized bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass
class StreamRead:
    """What :func:`read_mcap_stream` found.

    Attributes:
        messages: the whole messages, in file order.
        topics: topic -> schema name, every channel seen.
        complete: the data section ended properly (a DataEnd record or the footer was reached).
        problem: why reading stopped early ("" when complete).
        bytes_read: offset of the end of the last whole top-level record.
        size: the file's size.
    """

    messages: list[RawMessage] = field(default_factory=list)
    topics: dict[str, str] = field(default_factory=dict)
    complete: bool = False
    problem: str = ""
    bytes_read: int = 0
    size: int = 0


class _State:
    def __init__(self, out: StreamRead) -> None:
        self.out = out
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, tuple[str, str]] = {}


def _string(buf: memoryview, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise struct.error("string past the record")
    return bytes(buf[pos + 4 : end]).decode("utf-8"), end


def _records(buf: memoryview) -> Iterator[tuple[int, memoryview, int]]:
    """``(opcode, content, end offset)`` of each whole record in ``buf``; stops at the first that does not fit."""
    pos = 0
    while pos + 9 <= len(buf):
        op = buf[pos]
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        end = pos + 9 + length
        if op not in _KNOWN_OPCODES or end > len(buf):
            return
        yield op, buf[pos + 9 : end], end
        pos = end


def _handle(state: _State, op: int, content: memoryview) -> None:
    if op == _SCHEMA:
        (sid,) = struct.unpack_from("<H", content, 0)
        name, _ = _string(content, 2)
        state.schemas[sid] = name
    elif op == _CHANNEL:
        cid, sid = struct.unpack_from("<HH", content, 0)
        topic, _ = _string(content, 4)
        msgtype = state.schemas.get(sid, "")
        state.channels[cid] = (topic, msgtype)
        state.out.topics.setdefault(topic, msgtype)
    elif op == _MESSAGE:
        cid, _seq, log_time, _pub = struct.unpack_from("<HIQQ", content, 0)
        if cid in state.channels:
            topic, msgtype = state.channels[cid]
            state.out.messages.append(RawMessage(topic, msgtype, int(log_time), bytes(content[22:])))


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """As much of a (possibly cut-off) chunk as its bytes give."""
    if compression == "":
        return data
    if compression == "zstd":
        from backports.zstd import ZstdDecompressor

        return ZstdDecompressor().decompress(data)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size)
    raise ValueError(f"chunk compression '{compression}' is not supported")


def _chunk(state: _State, content: memoryview, whole: bool) -> int:
    """Read the records of a chunk record's ``content`` (cut off where ``whole`` is False); returns records read."""
    _start, _end, size, _crc = struct.unpack_from("<QQQI", content, 0)
    compression, pos = _string(content, 28)
    (length,) = struct.unpack_from("<Q", content, pos)
    data = bytes(content[pos + 8 : pos + 8 + length])
    try:
        inner = _decompress(compression, data, size)
    except Exception:  # noqa: BLE001 - a damaged cut-off stream: keep what came before it
        if whole:
            raise
        return 0
    n = 0
    for op, rec, _ in _records(memoryview(inner)):
        _handle(state, op, rec)
        n += 1
    return n


def read_mcap_stream(path: Path | str) -> StreamRead:
    """Every whole message of the MCAP file at ``path``, read front to back (see the module docstring)."""
    raw = Path(path).read_bytes()
    out = StreamRead(size=len(raw))
    if not raw.startswith(MAGIC):
        out.problem = "not an MCAP file (no MCAP magic at its start)"
        return out
    buf = memoryview(raw)
    state = _State(out)
    pos = len(MAGIC)
    out.bytes_read = pos
    while True:
        if pos == len(buf):
            out.problem = "the file ends without the data section's end record (cut off at a record boundary)"
            return out
        if pos + 9 > len(buf):
            out.problem = f"cut off in a record's header at byte {pos}"
            return out
        op = buf[pos]
        (length,) = struct.unpack_from("<Q", buf, pos + 1)
        if op not in _KNOWN_OPCODES:
            out.problem = f"damaged at byte {pos} (opcode 0x{op:02x} is not an MCAP record)"
            return out
        end = pos + 9 + length
        content = buf[pos + 9 : min(end, len(buf))]
        whole = end <= len(buf)
        try:
            if op == _CHUNK:
                _chunk(state, content, whole)
            elif whole:
                _handle(state, op, content)
        except (struct.error, UnicodeDecodeError, ValueError) as exc:
            out.problem = f"damaged record at byte {pos} ({exc})"
            return out
        if not whole:
            what = "chunk" if op == _CHUNK else "record"
            out.problem = f"cut off inside a {what} at byte {pos} (of {length + 9} bytes, {len(buf) - pos} present)"
            return out
        pos = end
        out.bytes_read = pos
        if op in (_DATA_END, _FOOTER):
            out.complete = True
            return out
