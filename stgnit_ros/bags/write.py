"""rosbag2 (MCAP), sqlite3 and ROS 1 bags: write them (test bags, the replay's output).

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

import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer

from stgnit_ros.bags.codec import msgtype_of, ros1_typestore, serialize, to_rosbags, typestore
from stgnit_ros.bags.topics import CLOCK_TOPIC, MAP_TOPIC, TRACKS_GT_TOPIC, TRACKS_TOPIC, TrackStep
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.ros.messages import clock_message, occupancy_grid_message, track_markers_message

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

#: The bag formats :func:`~stgnit_ros.bags.read.read_bag` reads (``storage`` of :func:`write_messages`).
STORAGES = ("mcap", "sqlite3", "ros1")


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
                conn = writer.add_connection(topic, msgtype_of(msg), typestore=typestore(), offered_qos_profiles=[qos])
                connections[topic] = conn
            writer.write(conn, int(log_time_ns), serialize(msg))
    if single_file:
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(target / f"{target.name}.mcap"), path)
        shutil.rmtree(target.parent)


def _write_ros1(path: Path, messages: Iterable[tuple[str, int, Any]]) -> None:
    from rosbags.rosbag1 import Writer as Ros1Writer

    store = ros1_typestore()
    connections: dict[str, Any] = {}
    with Ros1Writer(path) as writer:
        for topic, log_time_ns, msg in messages:
            name = msgtype_of(msg)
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

