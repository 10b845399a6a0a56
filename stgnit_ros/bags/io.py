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

from stgnit_ros.core.obstacles import OccupancyMap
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
    """A bag read into memory: messages in log-time order, custom data, topic types."""

    messages: list[BagMessage]
    custom_data: dict[str, str] = field(default_factory=dict)
    topics: dict[str, str] = field(default_factory=dict)

    def on(self, topic: str) -> list[BagMessage]:
        return [m for m in self.messages if m.topic == topic]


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


def to_rosbags(msg: Any) -> Any:
    """An rclpy message as the equal rosbags (Jazzy) dataclass, recursively."""
    cls = _typestore().types[_message_type_name(msg)]
    values = {}
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            value = to_rosbags(value)
        elif isinstance(value, list) and value and hasattr(value[0], "get_fields_and_field_types"):
            value = [to_rosbags(v) for v in value]
        elif isinstance(value, (array.array, np.ndarray)):
            value = np.asarray(value)
        elif isinstance(value, bytes):  # byte/octet fields
            value = value[0]
        values[name] = value
    return cls(**values)


def serialize(msg: Any) -> bytes:
    """CDR bytes of an rclpy message, padding zeroed (deterministic)."""
    return bytes(_typestore().serialize_cdr(to_rosbags(msg), _message_type_name(msg)))


def write_messages(path: Path | str, messages: Iterable[tuple[str, int, Any]], metadata: dict[str, str] | None = None) -> None:
    """Write ``(topic, log_time_ns, rclpy message)`` records to a new bag.

    ``path`` ending in ``.mcap`` gives a single MCAP file (readable by ``ros2 bag``
    and rosbags without a metadata.yaml); any other path a rosbag2 bag directory.
    Topics are added in order of first appearance; QoS from :data:`TOPIC_QOS`.
    """
    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path} exists already; not overwriting")
    single_file = path.suffix == ".mcap"
    target = Path(tempfile.mkdtemp(prefix="stgnit_bag_")) / path.stem if single_file else path
    connections: dict[str, Any] = {}
    with Writer(target, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for key, value in sorted((metadata or {}).items()):
            writer.set_custom_data(str(key), str(value))
        for topic, log_time_ns, msg in messages:
            conn = connections.get(topic)
            if conn is None:
                qos = TOPIC_QOS.get(topic, qos_profile(10))
                conn = writer.add_connection(topic, _message_type_name(msg), typestore=_typestore(), offered_qos_profiles=[qos])
                connections[topic] = conn
            writer.write(conn, int(log_time_ns), serialize(msg))
    if single_file:
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(target / f"{target.name}.mcap"), path)
        shutil.rmtree(target.parent)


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


def read_bag(path: Path | str, topics: Iterable[str] | None = None) -> Bag:
    """Read a rosbag2 bag (directory or ``.mcap`` file) into rclpy messages, in log-time order.

    Args:
        topics: only these topics (default: every topic whose message package is installed).
    """
    path = Path(path)
    wanted = set(topics) if topics is not None else None
    messages: list[BagMessage] = []
    with Reader(path) as reader:
        conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
        classes: dict[int, type] = {}
        for c in conns:
            try:
                classes[c.id] = message_class(c.msgtype)
            except (ImportError, AttributeError, ValueError):
                if wanted is not None:
                    raise
        types = {c.topic: c.msgtype for c in reader.connections}
        use = [c for c in conns if c.id in classes]
        for conn, t, raw in reader.messages(connections=use) if use else []:
            messages.append(BagMessage(conn.topic, conn.msgtype, int(t), deserialize_message(bytes(raw), classes[conn.id])))
    messages.sort(key=lambda m: m.log_time_ns)  # stable: write order among equal times
    custom: dict[str, str] = {}
    meta_file = path / "metadata.yaml"
    if path.is_dir() and meta_file.is_file():
        info = yaml.safe_load(meta_file.read_text())["rosbag2_bagfile_information"]
        custom = dict(info.get("custom_data") or {})
    return Bag(messages, custom, types)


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
