"""Read a bag into memory: every storage and format ``stgnit-replay`` takes, cut-off recordings included.

A rosbag2 bag directory (MCAP or sqlite3), a single ``.mcap`` file, a directory
without metadata.yaml holding one ``.mcap``, or a ROS 1 ``.bag``. A file that
cannot be used is a :class:`BagError` of one line naming it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from stgnit_ros.bags.codec import from_rosbags, message_class, typestore
from stgnit_ros.bags.mcap_stream import read_mcap_stream
from stgnit_ros.bags.topics import MAP_TOPIC, TRACKS_TOPIC, TrackStep
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.ros.messages import occupancy_map_from_grid, track_update_from_markers


@dataclass
class BagMessage:
    """One message of a bag: ``message`` is an rclpy message object."""

    topic: str
    msgtype: str
    log_time_ns: int
    message: Any


@dataclass
class Bag:
    """A bag read into memory: messages in log-time order, custom data, topic types.

    Attributes:
        topics: topic -> message type, every topic of the bag (read or not).
        path: where it was read from.
        truncated: why the bag was read only up to its last whole message ("" = read whole).
        undecodable: per topic, messages whose bytes are not their type (left out).
    """

    messages: list[BagMessage]
    custom_data: dict[str, str] = field(default_factory=dict)
    topics: dict[str, str] = field(default_factory=dict)
    path: str = ""
    truncated: str = ""
    undecodable: dict[str, int] = field(default_factory=dict)
    #: A cut-off bag: the latest log time of a whole message on any topic (everything logged before it was read).
    read_until_ns: int | None = None

    def on(self, topic: str) -> list[BagMessage]:
        return [m for m in self.messages if m.topic == topic]

    @property
    def last_ns(self) -> int:
        """The last log time read (on any topic of a cut-off bag; 0 for an empty one)."""
        last = self.messages[-1].log_time_ns if self.messages else 0
        return max(last, self.read_until_ns or 0)

    def extent(self) -> str:
        """How much was read: messages, seconds of bag, the last stamp."""
        if not self.messages:
            return "0 messages"
        first, last = self.messages[0].log_time_ns, self.last_ns
        return f"{len(self.messages)} messages, {(last - first) / 1e9:.1f} s of bag, last stamp {last / 1e9:.3f}"


class BagError(ValueError):
    """A bag that cannot be used: one line naming the file and the problem (the CLIs print it, exit status 2)."""


def _bag_kind(path: Path) -> tuple[str, Path]:
    """``("rosbag2" | "mcap" | "ros1", path to open)``, or :class:`BagError`."""
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "rosbag2", path
        mcaps = sorted(path.glob("*.mcap"))
        if len(mcaps) == 1:
            return "mcap", mcaps[0]
        held = sorted(p.name for p in path.iterdir())[:8]
        if mcaps:
            raise BagError(f"{path}: no metadata.yaml and {len(mcaps)} .mcap files ({', '.join(p.name for p in mcaps)}): give one of them")
        raise BagError(f"{path}: not a bag (no metadata.yaml and no .mcap file; holds {held or 'nothing'})")
    try:
        with path.open("rb") as f:
            head = f.read(13)
    except OSError as exc:
        raise BagError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if head.startswith(b"\x89MCAP"):
        return "mcap", path
    if head.startswith(b"#ROSBAG V2.0"):
        return "ros1", path
    if head.startswith(b"SQLite format"):
        raise BagError(f"{path}: a rosbag2 sqlite3 file: give its bag directory (with metadata.yaml)")
    if not head:
        raise BagError(f"{path}: empty file")
    raise BagError(f"{path}: not a bag (neither MCAP, rosbag2 nor ROS 1 .bag)")


def _decoder(msgtype: str, store: Any) -> tuple[Any, type | None]:
    """``(deserialize(raw) -> message, rclpy class or None)`` for CDR data; None if neither rclpy nor rosbags knows it."""
    try:
        cls = message_class(msgtype)
        return (lambda raw: deserialize_message(bytes(raw), cls)), cls
    except (ImportError, AttributeError, ValueError):
        if msgtype in store.types:
            return (lambda raw: store.deserialize_cdr(bytes(raw), msgtype)), None
    return None, None


@dataclass
class _Read:
    messages: list[BagMessage] = field(default_factory=list)
    topics: dict[str, str] = field(default_factory=dict)
    undecodable: dict[str, int] = field(default_factory=dict)
    truncated: str = ""
    #: Whole messages found on any topic (read or not), and the latest log time among them.
    found: int = 0
    last_ns: int | None = None


def _read_rosbag2(path: Path, wanted: set[str] | None) -> _Read:
    out = _Read()
    store = typestore()
    with Reader(path) as reader:
        out.topics = {c.topic: c.msgtype for c in reader.connections}
        decoders = {c.id: _decoder(c.msgtype, store)[0] for c in reader.connections if wanted is None or c.topic in wanted}
        use = [c for c in reader.connections if decoders.get(c.id) is not None]
        for conn, t, raw in reader.messages(connections=use) if use else []:
            _decode(out, conn.topic, conn.msgtype, int(t), raw, decoders[conn.id])
    return out


def _decode(out: _Read, topic: str, msgtype: str, t: int, raw: Any, decode: Any) -> None:
    try:
        out.messages.append(BagMessage(topic, msgtype, t, decode(raw)))
    except Exception:  # noqa: BLE001 - bytes that are not this type: counted, the rest is read
        out.undecodable[topic] = out.undecodable.get(topic, 0) + 1


def _read_mcap_stream(files: list[Path], wanted: set[str] | None) -> _Read:
    """The whole messages of cut-off or summary-less MCAP files (in order); ``truncated`` says where reading stopped."""
    out = _Read()
    store = typestore()
    for file in files:
        found = read_mcap_stream(file)
        out.topics.update(found.topics)
        out.found += len(found.messages)
        if found.messages:
            out.last_ns = max(out.last_ns or 0, max(m.log_time_ns for m in found.messages))
        decoders: dict[str, Any] = {}
        for m in found.messages:
            if wanted is not None and m.topic not in wanted:
                continue
            if m.topic not in decoders:
                decoders[m.topic] = _decoder(m.msgtype, store)[0]
            if decoders[m.topic] is not None:
                _decode(out, m.topic, m.msgtype, m.log_time_ns, m.data, decoders[m.topic])
        if not found.complete:
            out.truncated = f"{file.name}: {found.problem}; read up to the last whole message before it"
            break  # a later file of a split bag would leave a hole
    return out


def _read_ros1(path: Path, wanted: set[str] | None) -> _Read:
    from rosbags.rosbag1 import Reader as Ros1Reader
    from rosbags.typesys import get_types_from_msg

    out = _Read()
    store = get_typestore(Stores.ROS1_NOETIC)
    with Ros1Reader(path) as reader:
        out.topics = {c.topic: c.msgtype for c in reader.connections}
        decoders: dict[int, Any] = {}
        for c in reader.connections:
            if wanted is not None and c.topic not in wanted:
                continue
            if c.msgtype not in store.types and c.msgdef.data:
                store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
            if c.msgtype not in store.types:
                continue
            try:
                cls: type | None = message_class(c.msgtype)
            except (ImportError, AttributeError, ValueError):
                cls = None
            decoders[c.id] = (lambda raw, t=c.msgtype, k=cls: from_rosbags(store.deserialize_ros1(bytes(raw), t), k)
                              if k is not None else store.deserialize_ros1(bytes(raw), t))
        use = [c for c in reader.connections if c.id in decoders]
        for conn, t, raw in reader.messages(connections=use) if use else []:
            _decode(out, conn.topic, conn.msgtype, int(t), raw, decoders[conn.id])
    return out


def read_bag(path: Path | str, topics: Iterable[str] | None = None) -> Bag:
    """Read a bag into messages, in log-time order: a rosbag2 bag directory (MCAP or sqlite3), a ``.mcap`` file, a
    directory without metadata.yaml holding one ``.mcap``, or a ROS 1 ``.bag``.

    An MCAP recording that was cut off (no summary, no footer, a chunk ended part-way) is read up to its last whole
    message and :attr:`Bag.truncated` says so. Messages are rclpy messages; a type whose package is not installed
    here (``tf2_msgs``) comes as the rosbags dataclass, which has the same fields.

    Args:
        topics: only these topics (default: every topic whose type is known).

    Raises:
        BagError: one line naming the file and the problem (missing, unreadable, not a bag, nothing readable).
    """
    path = Path(path)
    wanted = set(topics) if topics is not None else None
    kind, target = _bag_kind(path)
    try:
        if kind == "ros1":
            read = _read_ros1(target, wanted)
        else:
            try:
                read = _read_rosbag2(target, wanted)
            except Exception as exc:  # noqa: BLE001 - rosbags refuses cut-off files: read them front to back
                files = [target] if kind == "mcap" else _bag_files(target, ".mcap")
                if not files:
                    raise BagError(f"{path}: {_one_line(exc)}") from None
                read = _read_mcap_stream(files, wanted)
                if not read.truncated:  # the files are whole: the failure was elsewhere
                    read.truncated = f"not readable as a whole bag ({_one_line(exc)}); read front to back"
    except BagError:
        raise
    except Exception as exc:  # noqa: BLE001 - any reader failure is one line, not a traceback
        raise BagError(f"{path}: {_one_line(exc)}") from None
    if read.truncated and not read.messages and not read.found:
        raise BagError(f"{path}: nothing readable: {read.truncated}")
    read.messages.sort(key=lambda m: m.log_time_ns)  # stable: write order among equal times
    custom: dict[str, str] = {}
    meta_file = path / "metadata.yaml"
    if path.is_dir() and meta_file.is_file():
        try:
            info = yaml.safe_load(meta_file.read_text())["rosbag2_bagfile_information"]
            custom = dict(info.get("custom_data") or {})
        except Exception:  # noqa: BLE001 - the messages were read; the custom data is optional
            custom = {}
    return Bag(read.messages, custom, read.topics, str(path), read.truncated, read.undecodable, read.last_ns)


def _bag_files(directory: Path, suffix: str) -> list[Path]:
    """The bag's files named in its metadata.yaml (or the directory's ``*suffix`` files), in order."""
    try:
        info = yaml.safe_load((directory / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        names = [directory / n for n in info.get("relative_file_paths") or []]
        files = [p for p in names if p.suffix == suffix and p.is_file()]
    except Exception:  # noqa: BLE001 - a damaged metadata.yaml: fall back to the files present
        files = []
    return files or sorted(directory.glob(f"*{suffix}"))


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 300 else text[:297] + "..."


def track_steps(bag: Bag, topic: str = TRACKS_TOPIC) -> list[TrackStep]:
    """The :class:`TrackStep` of each MarkerArray on ``topic`` (body markers, all namespaces)."""
    steps = []
    for m in bag.on(topic):
        update = track_update_from_markers(m.message)
        stamp = int(update.stamps_ns.max()) if len(update.stamps_ns) else m.log_time_ns
        ids = np.array([k[1] for k in update.keys], dtype=np.int64)
        steps.append(TrackStep(stamp, ids, update.positions))
    return steps


def bag_grid(bag: Bag, occupied_threshold: int = 65) -> OccupancyMap | None:
    """The last ``/map`` of the bag, or None."""
    maps = bag.on(MAP_TOPIC)
    return occupancy_map_from_grid(maps[-1].message, occupied_threshold) if maps else None
