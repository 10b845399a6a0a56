"""The input messages (``tracks``, ``map``, ``/clock``) <-> arrays, and what every message module shares: stamps,
marker constants and the fast construction of generated messages (common_interfaces only).

The outputs are built in their own modules: ``path_markers`` (``predicted_paths``), ``point_cloud``
(``predicted_points``), ``costmap_message`` (``predicted_costmap``), ``typed_output`` (``predicted_people``) and
``diagnostics`` (``/diagnostics``).

Parsing reads fields by name only, so it accepts rclpy messages and rosbags'
deserialized dataclasses alike; building returns rclpy messages (the node
publishes them, the bag tools serialize them with ``rclpy.serialization``).

Input format (``tracks``, ``visualization_msgs/MarkerArray``): one marker per
pedestrian, track key ``(ns, id)``, position ``pose.position`` in
``header.frame_id`` at ``header.stamp``. ``action`` ADD/MODIFY = observed,
DELETE = track ended, DELETEALL = every track not (re-)added later in the same
array ended. Only body markers (CUBE, SPHERE, CYLINDER, MESH_RESOURCE) are
pedestrians; others (labels, arrows) are skipped and counted.

Every ADD marker ends up either as an observation of the returned
:class:`TrackUpdate` or in one of its counters: ``dropped["unknown_action"]``
(other actions), ``skipped`` ``namespace_not_selected``, ``not_body_marker``,
``duplicate_marker`` (a later marker of the same key in the array, ADD or
DELETE, wins) or ``cleared_by_deleteall`` (a later DELETEALL takes it back).
"""

from __future__ import annotations

import array
import contextlib
import copy
import gc
from collections import Counter
from collections.abc import Collection, Iterator
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, Quaternion
from nav_msgs.msg import OccupancyGrid
from rosgraph_msgs.msg import Clock
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.service import ALL_NAMESPACES, BadMessage, TrackUpdate

# Marker constants (numeric, so rosbags dataclasses compare the same way).
ADD = 0  # MODIFY has the same value
DELETE = 2
DELETEALL = 3
CYLINDER = 3
LINE_STRIP = 4
#: CUBE, SPHERE, CYLINDER, MESH_RESOURCE: the marker types that are pedestrians.
BODY_TYPES = frozenset({1, 2, 3, 10})


def stamp_to_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` -> int nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_to_duration(ns: int) -> Duration:
    ns = int(ns)
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# --- input: tracks --------------------------------------------------------------


def track_update_from_markers(msg: Any, namespaces: Collection[str] = (ALL_NAMESPACES,)) -> TrackUpdate:
    """``visualization_msgs/MarkerArray`` -> :class:`TrackUpdate` (rules in the module docstring).

    Args:
        msg: the MarkerArray (rclpy or rosbags).
        namespaces: marker namespaces that carry pedestrians; ``"*"`` = all.
    """
    select_all = ALL_NAMESPACES in namespaces
    wanted = set(namespaces)
    dropped: Counter = Counter()
    skipped: Counter = Counter()
    seen: dict[tuple[str, int], tuple[float, float, int, str]] = {}
    deleted: set[tuple[str, int]] = set()
    clear = False
    markers = msg.markers
    if len(markers) == 0:
        dropped["empty_array"] += 1
    for m in markers:
        if not select_all and m.ns not in wanted:
            skipped["namespace_not_selected"] += 1
            continue
        action = m.action
        if action == DELETEALL:
            clear = True
            if seen:
                skipped["cleared_by_deleteall"] += len(seen)  # observations the DELETEALL takes back
            seen.clear()
            deleted.clear()
            continue
        key = (str(m.ns), int(m.id))
        if action == DELETE:
            if seen.pop(key, None) is not None:
                skipped["duplicate_marker"] += 1  # an observation of the track the DELETE ends
            deleted.add(key)
        elif action != ADD:
            dropped["unknown_action"] += 1
        elif m.type not in BODY_TYPES:
            skipped["not_body_marker"] += 1
        else:
            if key in seen:
                skipped["duplicate_marker"] += 1
            p = m.pose.position
            seen[key] = (float(p.x), float(p.y), stamp_to_ns(m.header.stamp), str(m.header.frame_id))
    keys = list(seen)
    values = list(seen.values())
    return TrackUpdate(
        keys=keys,
        positions=np.array([v[:2] for v in values], dtype=np.float64).reshape(len(keys), 2),
        stamps_ns=np.array([v[2] for v in values], dtype=np.int64),
        frame_ids=[v[3] for v in values],
        ended=sorted(deleted - set(keys)),
        clear=clear,
        dropped=dropped,
        skipped=skipped,
    )


def track_markers_message(ids: np.ndarray, positions: np.ndarray, frame_id: str, stamp_ns: int, namespace: str = "people") -> MarkerArray:
    """What a tracker publishes: one CYLINDER per pedestrian (``ids [N]``, ``positions [N, 2]``).

    The markers are shallow copies of one template (shared header, scale, colour; own pose).
    """
    header = Header(frame_id=frame_id, stamp=ns_to_stamp(stamp_ns))
    template = Marker(header=header, ns=namespace, id=0, type=CYLINDER, action=ADD)
    template.scale.x, template.scale.y, template.scale.z = 0.5, 0.5, 1.7
    template.color = ColorRGBA(r=0.2, g=0.5, b=1.0, a=0.8)
    upright = Quaternion(w=1.0)
    markers = []
    for track_id, (x, y) in zip(np.asarray(ids).tolist(), np.asarray(positions, dtype=np.float64).reshape(-1, 2).tolist()):
        m = marker_copy(template)
        m.id = int(track_id)
        m.pose = Pose(position=Point(x=x, y=y, z=0.85), orientation=upright)
        markers.append(m)
    return MarkerArray(markers=markers)


# --- input: map -----------------------------------------------------------------


def occupancy_map_from_grid(msg: Any, occupied_threshold: int = 65) -> OccupancyMap:
    """``nav_msgs/OccupancyGrid`` -> :class:`OccupancyMap`; raises :class:`BadMessage` for unusable grids."""
    info = msg.info
    width, height, resolution = int(info.width), int(info.height), float(info.resolution)
    frame_id = str(msg.header.frame_id)
    if not np.isfinite(resolution) or resolution <= 0:
        raise BadMessage("map_bad_resolution", f"map resolution {resolution} is not > 0")
    try:
        data = np.frombuffer(msg.data, dtype=np.int8)
    except TypeError:  # a plain sequence
        data = np.asarray(msg.data, dtype=np.int8)
    if data.size != width * height:
        raise BadMessage("map_size_mismatch", f"map has {data.size} cells for {width} x {height}")
    q = info.origin.orientation
    quat = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    if not (np.allclose(quat[:3], 0.0, atol=1e-6) and (abs(abs(quat[3]) - 1.0) < 1e-6 or quat[3] == 0.0)):
        raise BadMessage("map_rotated", f"map origin orientation {quat.tolist()} is not the identity (rotated grids are not supported)")
    origin = np.array([info.origin.position.x, info.origin.position.y], dtype=np.float64)
    if not np.isfinite(origin).all():
        raise BadMessage("map_bad_origin", f"map origin {origin.tolist()} is not finite")
    if not frame_id:
        raise BadMessage("map_empty_frame_id", "map without header.frame_id")
    return OccupancyMap.from_values(data.reshape(height, width), resolution, origin, occupied_threshold, frame_id)


def grid_message(cells: np.ndarray, resolution: float, origin: np.ndarray, frame_id: str, stamp_ns: int) -> OccupancyGrid:
    """``nav_msgs/OccupancyGrid`` of the int8 ``cells [H, W]`` (row-major from the origin cell, unrotated) at ``stamp_ns``."""
    msg = OccupancyGrid()
    msg.header = Header(frame_id=frame_id, stamp=ns_to_stamp(stamp_ns))
    height, width = cells.shape
    msg.info.map_load_time = ns_to_stamp(stamp_ns)
    msg.info.resolution = float(resolution)
    msg.info.width, msg.info.height = int(width), int(height)
    msg.info.origin.position.x, msg.info.origin.position.y = (float(v) for v in origin)
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array("b", np.ascontiguousarray(cells, dtype=np.int8).tobytes())
    return msg


def occupancy_grid_message(grid: OccupancyMap, stamp_ns: int, frame_id: str | None = None) -> OccupancyGrid:
    """:class:`OccupancyMap` -> ``nav_msgs/OccupancyGrid`` (occupied 100, free 0)."""
    return grid_message(np.where(grid.occupied, 100, 0).astype(np.int8), grid.resolution, grid.origin,
                        frame_id or grid.frame_id, stamp_ns)


#: Whether the generated message classes have the slot layout the fast builders below rely on
#: (rosidl_generator_py: one ``_<field>`` slot per field and ``_check_fields``); else the plain constructors are used.
_FAST_MESSAGES = ({"_x", "_y", "_z", "_check_fields"} <= set(Point.__slots__) and "_check_fields" in Marker.__slots__
                  and {"_r", "_g", "_b", "_a", "_check_fields"} <= set(ColorRGBA.__slots__))
_CHECK_FIELDS = Point()._check_fields if _FAST_MESSAGES else False  # what the generated constructors set (ROS_PYTHON_CHECK_FIELDS)


def ground_points(xy: list[list[float]]) -> list[Point]:
    """``Point``s at ``z = 0`` of ``[[x, y], ...]`` (Python floats), equal to ``Point(x=x, y=y)``.

    Built from their slots: a tick publishes K x P x 12 of them, and the generated constructor
    (keyword parsing, three property setters) was a fifth of the messages' time.
    """
    if not _FAST_MESSAGES:
        return [Point(x=x, y=y) for x, y in xy]
    new, out = Point.__new__, []
    for x, y in xy:
        p = new(Point)
        p._x, p._y, p._z, p._check_fields = x, y, 0.0, _CHECK_FIELDS
        out.append(p)
    return out


@contextlib.contextmanager
def no_collection() -> Iterator[None]:
    """Pause the garbage collector while a large message is built (then restore it as it was).

    An output message of a tick is tens of thousands of generated message objects (200 tracks x 3 modes x 12
    points; five times that at 1000) that hold no reference cycles: collecting while they are made walks all of
    them again at each collection that the allocations trigger, a cost that grows faster than the message
    (measured at 1000 tracks: ``predicted_people`` 96 -> 36 ms, ``predicted_paths`` 53 -> 23 ms).
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def slot_copier(cls: type) -> Any:
    """A function that returns a shallow copy of an instance of the generated message class ``cls`` (every slot
    copied by one straight-line statement: no loop over the slots, no attribute lookups by name)."""
    slots = tuple(cls.__slots__)
    if not all(s.isidentifier() for s in slots):
        raise ValueError(f"{cls.__name__}: slot names {slots} are not identifiers")
    body = "".join(f"    o.{s} = m.{s}\n" for s in slots)
    namespace: dict[str, Any] = {"_new": cls.__new__, "_cls": cls}
    exec(f"def copy_message(m):\n    o = _new(_cls)\n{body}    return o\n", namespace)  # noqa: S102 - code built from slot names
    return namespace["copy_message"]


_MARKER_COPY = slot_copier(Marker) if _FAST_MESSAGES else None


def marker_copy(marker: Marker) -> Marker:
    """A shallow copy of ``marker`` (its sub-messages shared), as ``copy.copy`` makes it, in a tenth of the time."""
    if _MARKER_COPY is None:
        return copy.copy(marker)
    return _MARKER_COPY(marker)


def colour(r: float, g: float, b: float, a: float) -> ColorRGBA:
    """``ColorRGBA(r=r, g=g, b=b, a=a)`` of Python floats, built from its slots (a tick colours K x P markers)."""
    if not _FAST_MESSAGES:
        return ColorRGBA(r=r, g=g, b=b, a=a)
    c = ColorRGBA.__new__(ColorRGBA)
    c._r, c._g, c._b, c._a, c._check_fields = r, g, b, a, _CHECK_FIELDS
    return c


def clock_message(stamp_ns: int) -> Clock:
    return Clock(clock=ns_to_stamp(stamp_ns))
