"""rosbag2 (MCAP) bags of tracked pedestrians: write them, read them back.

A bag made by :func:`write_bag` holds ``/tracks`` and ``/tracks_gt``
(``visualization_msgs/MarkerArray``, one CYLINDER per pedestrian), ``/map``
once (``nav_msgs/OccupancyGrid``, offered reliable + transient_local like
map_server, so ``ros2 bag play`` latches it) and ``/clock`` at every step, for
``use_sim_time``. Messages are built with :mod:`stgnit_ros.ros.messages` and
serialized with ``rclpy.serialization``; ``rosbags`` writes the container with
the Jazzy message definitions, so ``ros2 bag`` (Jazzy) reads it. Same inputs,
same bytes.
"""

from __future__ import annotations

import array
import dataclasses
import importlib
import shutil
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rclpy.serialization import deserialize_message
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from stgnit_ros.bags.mcap_stream import read_mcap_stream
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.tf_buffer import TfBuffer
from stgnit_ros.ros.messages import (
    clock_message,
    occupancy_grid_message,
    occupancy_map_from_grid,
    track_markers_message,
    track_update_from_markers,
)

TRACKS_TOPIC = "/tracks"
TRACKS_GT_TOPIC = "/tracks_gt"
MAP_TOPIC = "/map"
CLOCK_TOPIC = "/clock"

MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
CLOCK = "rosgraph_msgs/msg/Clock"

_INFINITE = QosTime(sec=9223372036, nsec=854775807)


def qos_profile(depth: int, transient_local: bool = False, reliable: bool = True) -> Qos:
    """An offered QoS profile as rosbag2 records it."""
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=_INFINITE,
        lifespan=_INFINITE,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_INFINITE,
        avoid_ros_namespace_conventions=False,
    )


#: Offered QoS per topic (anything else: reliable, volatile, depth 10).
TOPIC_QOS = {MAP_TOPIC: qos_profile(1, transient_local=True), CLOCK_TOPIC: qos_profile(1)}


@dataclass
class TrackStep:
    """The tracks observed at one 0.4 s step (one MarkerArray).

    Attributes:
        stamp_ns: detection time (header.stamp, and the bag's log time).
        ids: ``[N]`` int track ids.
        positions: ``[N, 2]`` float metres in the bag's frame.
    """

    stamp_ns: int
    ids: np.ndarray
    positions: np.ndarray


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


@lru_cache(maxsize=1)
def _typestore() -> Any:
    return get_typestore(Stores.ROS2_JAZZY)


def message_class(msgtype: str) -> type:
    """``"pkg/msg/Name"`` -> the rclpy message class (ImportError if that package is missing)."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _message_type_name(msg: Any) -> str:
    module = type(msg).__module__.split(".")  # e.g. visualization_msgs.msg._marker_array
    return f"{module[0]}/{module[1]}/{type(msg).__name__}"


def to_rosbags(msg: Any, store: Any = None) -> Any:
    """An rclpy message as the equal rosbags dataclass (Jazzy, or ``store``'s type of the same name), recursively.

    A rosbags dataclass is converted between stores the same way. Fields the target type lacks are dropped;
    fields it has and the message lacks (a ROS 1 header's ``seq``) are 0.
    """
    store = store or _typestore()
    if hasattr(msg, "__msgtype__"):
        name = msg.__msgtype__
        source = {f.name: getattr(msg, f.name) for f in dataclasses.fields(msg)}
    else:
        name = _message_type_name(msg)
        source = {n: getattr(msg, n) for n in msg.get_fields_and_field_types()}
    cls = store.types[name]
    values = {}
    for f in dataclasses.fields(cls):
        if f.name == "__msgtype__":
            continue
        if f.name not in source:
            values[f.name] = 0
            continue
        value = source[f.name]
        if hasattr(value, "get_fields_and_field_types") or hasattr(value, "__msgtype__"):
            value = to_rosbags(value, store)
        elif isinstance(value, list) and value and (hasattr(value[0], "get_fields_and_field_types") or hasattr(value[0], "__msgtype__")):
            value = [to_rosbags(v, store) for v in value]
        elif isinstance(value, (array.array, np.ndarray)):
            value = np.asarray(value)
        elif isinstance(value, bytes):  # byte/octet fields
            value = value[0]
        values[f.name] = value
    return cls(**values)


def _msgtype(msg: Any) -> str:
    return msg.__msgtype__ if hasattr(msg, "__msgtype__") else _message_type_name(msg)


def serialize(msg: Any) -> bytes:
    """CDR bytes of an rclpy message (or a rosbags Jazzy dataclass), padding zeroed (deterministic)."""
    return bytes(_typestore().serialize_cdr(to_rosbags(msg), _msgtype(msg)))


#: ``tf2_msgs/msg/TFMessage`` as ROS 1 defines it (rosbags' ROS 1 store does not carry it).
_ROS1_TF_MESSAGE = "geometry_msgs/TransformStamped[] transforms\n"


def _ros1_typestore() -> Any:
    from rosbags.typesys import get_types_from_msg

    store = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        store.register(get_types_from_msg(_ROS1_TF_MESSAGE, "tf2_msgs/msg/TFMessage"))
    return store


def write_messages(path: Path | str, messages: Iterable[tuple[str, int, Any]], metadata: dict[str, str] | None = None,
                   storage: str = "mcap") -> None:
    """Write ``(topic, log_time_ns, message)`` records to a new bag (rclpy messages or rosbags Jazzy dataclasses).

    ``storage``: ``"mcap"`` (``path`` ending in ``.mcap`` gives a single MCAP file, readable by ``ros2 bag`` and
    rosbags without a metadata.yaml; any other path a rosbag2 bag directory), ``"sqlite3"`` (a rosbag2 bag directory
    with a ``.db3``) or ``"ros1"`` (a ROS 1 ``.bag`` file; no custom metadata). Topics are added in order of first
    appearance; QoS from :data:`TOPIC_QOS`.
    """
    path = Path(path)
    if storage not in STORAGES:
        raise ValueError(f"storage {storage!r} is not one of {list(STORAGES)}")
    if path.exists():
        raise FileExistsError(f"{path} exists already; not overwriting")
    if storage == "ros1":
        _write_ros1(path, messages)
        return
    single_file = path.suffix == ".mcap" and storage == "mcap"
    target = Path(tempfile.mkdtemp(prefix="stgnit_bag_")) / path.stem if single_file else path
    connections: dict[str, Any] = {}
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(target, version=9, storage_plugin=plugin) as writer:
        for key, value in sorted((metadata or {}).items()):
            writer.set_custom_data(str(key), str(value))
        for topic, log_time_ns, msg in messages:
            conn = connections.get(topic)
            if conn is None:
                qos = TOPIC_QOS.get(topic, qos_profile(10))
                conn = writer.add_connection(topic, _msgtype(msg), typestore=_typestore(), offered_qos_profiles=[qos])
                connections[topic] = conn
            writer.write(conn, int(log_time_ns), serialize(msg))
    if single_file:
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(target / f"{target.name}.mcap"), path)
        shutil.rmtree(target.parent)


def _write_ros1(path: Path, messages: Iterable[tuple[str, int, Any]]) -> None:
    from rosbags.rosbag1 import Writer as Ros1Writer

    store = _ros1_typestore()
    connections: dict[str, Any] = {}
    with Ros1Writer(path) as writer:
        for topic, log_time_ns, msg in messages:
            name = _msgtype(msg)
            conn = connections.get(topic)
            if conn is None:
                conn = connections[topic] = writer.add_connection(topic, name, typestore=store, latching=int(topic == MAP_TOPIC))
            writer.write(conn, int(log_time_ns), bytes(store.serialize_ros1(to_rosbags(msg, store), name)))


def write_bag(
    path: Path | str,
    frame_id: str,
    tracks: list[TrackStep],
    tracks_gt: list[TrackStep] | None = None,
    grid: OccupancyMap | None = None,
    metadata: dict[str, str] | None = None,
    namespace: str = "people",
) -> None:
    """Write a rosbag2 MCAP bag directory of tracked pedestrians (see the module docstring).

    Args:
        path: new bag directory.
        frame_id: frame of every marker (and of the map when ``grid.frame_id`` is empty).
        tracks: what the tracker saw, one step per MarkerArray (log time = stamp).
        tracks_gt: ground truth in the same format (``/tracks_gt``), optional.
        grid: the static map, written once at the first stamp.
        metadata: stored in the bag's custom data (source, occlusion settings, seed, ...).
        namespace: marker namespace of the pedestrians.
    """
    records: list[tuple[int, int, str, Any]] = []  # (time, order, topic, msg): sorted, so output is deterministic
    stamps = sorted({int(s.stamp_ns) for s in tracks} | {int(s.stamp_ns) for s in tracks_gt or []})
    for t in stamps:
        records.append((t, 0, CLOCK_TOPIC, clock_message(t)))
    if grid is not None and stamps:
        records.append((stamps[0], 1, MAP_TOPIC, occupancy_grid_message(grid, stamps[0], grid.frame_id or frame_id)))
    for order, (topic, steps) in enumerate([(TRACKS_TOPIC, tracks), (TRACKS_GT_TOPIC, tracks_gt or [])], start=2):
        for step in steps:
            msg = track_markers_message(step.ids, step.positions, frame_id, step.stamp_ns, namespace)
            records.append((int(step.stamp_ns), order, topic, msg))
    records.sort(key=lambda r: (r[0], r[1]))
    write_messages(path, ((topic, t, msg) for t, _, topic, msg in records), metadata)


class BagError(ValueError):
    """A bag that cannot be used: one line naming the file and the problem (the CLIs print it, exit status 2)."""


#: The bag formats :func:`read_bag` reads (``storage`` of :func:`write_messages`).
STORAGES = ("mcap", "sqlite3", "ros1")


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


def from_rosbags(obj: Any, cls: type) -> Any:
    """A rosbags message dataclass (any store, e.g. ROS 1) as the rclpy message ``cls``: fields by name, the
    rest left at their defaults (a ROS 1 header's ``seq`` is dropped)."""
    msg = cls()
    for name, ftype in cls.get_fields_and_field_types().items():
        if not hasattr(obj, name):
            continue
        value = getattr(obj, name)
        current = getattr(msg, name)
        if hasattr(current, "get_fields_and_field_types"):
            value = from_rosbags(value, type(current))
        elif ftype.startswith("sequence<") and "/" in ftype:
            package, name_ = ftype[len("sequence<"):-1].split(",")[0].split("/")
            inner = message_class(f"{package}/msg/{name_}")
            value = [from_rosbags(v, inner) for v in value]
        elif isinstance(value, np.ndarray):
            value = value.tolist()
        elif ftype in ("byte", "octet") and isinstance(value, int):
            value = bytes([value])
        setattr(msg, name, value)
    return msg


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
    store = _typestore()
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
    store = _typestore()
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


TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"


def feed_tf(buffer: TfBuffer, msg: Any, static: bool = False) -> int:
    """Add the transforms of one ``tf2_msgs/TFMessage`` (rclpy or rosbags) to ``buffer``; returns how many it took
    (the rest, unusable, are counted in ``buffer.rejected``)."""
    taken = 0
    for ts in msg.transforms:
        t, q = ts.transform.translation, ts.transform.rotation
        stamp = int(ts.header.stamp.sec) * 1_000_000_000 + int(ts.header.stamp.nanosec)
        taken += buffer.set_transform(str(ts.header.frame_id), str(ts.child_frame_id), stamp, (t.x, t.y, t.z),
                                      (q.x, q.y, q.z, q.w), static=static)
    return taken


def tf_message(transforms: Iterable[tuple[int, str, str, tuple[float, float, float], tuple[float, float, float, float]]]) -> Any:
    """A ``tf2_msgs/TFMessage`` (rosbags dataclass, for :func:`write_messages`) of
    ``(stamp_ns, parent, child, translation xyz, rotation xyzw)`` transforms."""
    types = _typestore().types
    header, time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    vector, quaternion = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]
    stamped, transform = types["geometry_msgs/msg/TransformStamped"], types["geometry_msgs/msg/Transform"]
    out = []
    for stamp, parent, child, (x, y, z), (qx, qy, qz, qw) in transforms:
        when = time(sec=int(stamp) // 1_000_000_000, nanosec=int(stamp) % 1_000_000_000)
        pose = transform(translation=vector(x=float(x), y=float(y), z=float(z)),
                         rotation=quaternion(x=float(qx), y=float(qy), z=float(qz), w=float(qw)))
        out.append(stamped(header=header(stamp=when, frame_id=parent), child_frame_id=child, transform=pose))
    return types[TF_MESSAGE](transforms=out)
