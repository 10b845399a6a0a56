"""Message <-> array conversion for the predictor node (common_interfaces only).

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
import copy
from collections import Counter
from collections.abc import Collection
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from nav_msgs.msg import OccupancyGrid
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.config import STEP_S, T_PRED
from stgnit_ros.core.cost_grid import CostGrid, tick_cost_grid
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.service import ALL_NAMESPACES, BadMessage, Health, ServiceConfig, TickResult, TrackUpdate

# Marker constants (numeric, so rosbags dataclasses compare the same way).
ADD = 0  # MODIFY has the same value
DELETE = 2
DELETEALL = 3
CYLINDER = 3
LINE_STRIP = 4
#: CUBE, SPHERE, CYLINDER, MESH_RESOURCE: the marker types that are pedestrians.
BODY_TYPES = frozenset({1, 2, 3, 10})

#: Namespace of the model's paths of mode ``k`` of the tracks of source (tracker) namespace ``ns`` (published order:
#: 0 = the single guess, or the most likely); the marker id is the source id, so (ns, id) is the input identity.
PATH_NAMESPACE = "stgnit/{ns}/mode{k}"
PATH_WIDTH_M = 0.06
#: Marker colour of a model path from its mode probability: ``LOW_COLOUR`` at 0 to ``HIGH_COLOUR`` at 1;
#: alpha ``ALPHA_MIN + (1 - ALPHA_MIN) * p`` (unranked models give every mode 1/K: all alike).
LOW_COLOUR = (1.0, 0.85, 0.2)
HIGH_COLOUR = (0.9, 0.15, 0.05)
ALPHA_MIN = 0.3
#: Namespace of the fallback paths of source namespace ``ns`` (tracks held but not predicted by the model).
FALLBACK_NAMESPACE = "stgnit/{ns}/fallback"
FALLBACK_COLOUR = (0.55, 0.55, 0.65, 0.8)
#: Height of the CYLINDER drawn for a stationary fallback (a disc of ``fallback_radius``).
FALLBACK_DISC_HEIGHT_M = 0.05

#: ``source`` field of ``predicted_points``.
SOURCE_MODEL = 0
SOURCE_FALLBACK_CV = 1
SOURCE_FALLBACK_STATIONARY = 2
_FALLBACK_SOURCE = {"cv": SOURCE_FALLBACK_CV, "stationary": SOURCE_FALLBACK_STATIONARY}
#: ``cloud_modes`` values: every published mode, mode 0 only, modes at or above ``cloud_min_probability``.
CLOUD_MODES = ServiceConfig.CLOUD_MODES
#: Points of the ring drawn around a point when it is inflated (``cloud_inflation_m`` > 0, stationary fallbacks).
RING_POINTS = 8
#: The ``ServiceConfig`` fields that shape ``predicted_points``.
_CLOUD_FIELDS = ("cloud_horizon_s", "cloud_modes", "cloud_min_probability", "cloud_inflation_m", "cloud_z_m")

#: ``predicted_points`` layout (28-byte little-endian points): x, y, z, t (float32, s ahead of the stamp),
#: probability (float32), track_id (uint32), mode (uint8), source (uint8: 0 model, 1 fallback cv, 2 fallback stationary).
POINT_DTYPE = np.dtype(
    {"names": ["x", "y", "z", "t", "probability", "track_id", "mode", "source"],
     "formats": ["<f4", "<f4", "<f4", "<f4", "<f4", "<u4", "u1", "u1"],
     "offsets": [0, 4, 8, 12, 16, 20, 24, 25], "itemsize": 28}
)
_POINT_FIELDS = [("x", PointField.FLOAT32), ("y", PointField.FLOAT32), ("z", PointField.FLOAT32), ("t", PointField.FLOAT32),
                 ("probability", PointField.FLOAT32), ("track_id", PointField.UINT32), ("mode", PointField.UINT8),
                 ("source", PointField.UINT8)]
_POINT_FIELD_TYPES = {PointField.FLOAT32: "<f4", PointField.UINT32: "<u4", PointField.UINT8: "u1", PointField.INT8: "i1",
                      PointField.INT16: "<i2", PointField.UINT16: "<u2", PointField.INT32: "<i4", PointField.FLOAT64: "<f8"}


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


def occupancy_grid_message(grid: OccupancyMap, stamp_ns: int, frame_id: str | None = None) -> OccupancyGrid:
    """:class:`OccupancyMap` -> ``nav_msgs/OccupancyGrid`` (occupied 100, free 0)."""
    msg = OccupancyGrid()
    msg.header = Header(frame_id=frame_id or grid.frame_id, stamp=ns_to_stamp(stamp_ns))
    height, width = grid.occupied.shape
    msg.info.map_load_time = ns_to_stamp(stamp_ns)
    msg.info.resolution = float(grid.resolution)
    msg.info.width, msg.info.height = int(width), int(height)
    msg.info.origin.position.x, msg.info.origin.position.y = (float(v) for v in grid.origin)
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array("b", np.where(grid.occupied, 100, 0).astype(np.int8).tobytes())
    return msg


# --- output ---------------------------------------------------------------------


def mode_order(ranked: bool, guess_first: bool) -> str:
    """What mode 0 and the order of the published modes mean (``/diagnostics`` "modes")."""
    if not ranked:
        return "unranked (probability 1/K each)"
    if guess_first:
        return "ranked, single guess first (mode 0: trained for the least expected error; the others by probability)"
    return "ranked (the model scores its modes; mode 0 the most probable)"


def mode_probabilities(result: TickResult) -> np.ndarray:
    """``[K, P]`` probability of each published mode of each predicted track (1/K where one is not finite)."""
    n_modes, _, n_tracks, _ = result.paths.shape
    prob = np.asarray(result.probabilities, dtype=np.float64)[:n_modes].reshape(n_modes, n_tracks)
    return np.where(np.isfinite(prob), prob, 1.0 / max(n_modes, 1))


def fallbacks(result: TickResult) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The fallback tracks of ``result``: ``(source ids [F], paths [T_PRED, F, 2], source [F] uint8, radius [F])``."""
    ids = np.asarray(result.fallback_ids, dtype=np.int64).reshape(-1)
    n = len(ids)
    paths = np.asarray(result.fallback_paths, dtype=np.float64).reshape(T_PRED, n, 2)
    source = np.array([_FALLBACK_SOURCE[str(k)] for k in np.asarray(result.fallback_kind).tolist()], dtype=np.uint8).reshape(n)
    radius = np.asarray(result.fallback_radius, dtype=np.float64).reshape(n)
    return ids, paths, source, radius


def probability_colour(prob: np.ndarray) -> np.ndarray:
    """``[..., 4]`` RGBA of model paths of mode probability ``prob [...]`` (see ``LOW_COLOUR``)."""
    p = np.clip(np.asarray(prob, dtype=np.float64), 0.0, 1.0)[..., None]
    rgb = (1 - p) * np.asarray(LOW_COLOUR) + p * np.asarray(HIGH_COLOUR)
    return np.concatenate([rgb, ALPHA_MIN + (1 - ALPHA_MIN) * p], axis=-1)


#: Whether the generated message classes have the slot layout the fast builders below rely on
#: (rosidl_generator_py: one ``_<field>`` slot per field and ``_check_fields``); else the plain constructors are used.
_FAST_MESSAGES = {"_x", "_y", "_z", "_check_fields"} <= set(Point.__slots__) and "_check_fields" in Marker.__slots__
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


_MARKER_SLOTS = tuple(Marker.__slots__)


def marker_copy(marker: Marker) -> Marker:
    """A shallow copy of ``marker`` (its sub-messages shared), as ``copy.copy`` makes it, in a third of the time."""
    if not _FAST_MESSAGES:
        return copy.copy(marker)
    out = Marker.__new__(Marker)
    for slot in _MARKER_SLOTS:
        setattr(out, slot, getattr(marker, slot))
    return out


def path_namespace(source_ns: str, mode: int) -> str:
    """Marker namespace of the model's mode ``mode`` paths of the tracks of tracker namespace ``source_ns``."""
    return PATH_NAMESPACE.format(ns=source_ns, k=mode)


def fallback_namespace(source_ns: str) -> str:
    """Marker namespace of the fallback paths of the tracks of tracker namespace ``source_ns``."""
    return FALLBACK_NAMESPACE.format(ns=source_ns)


def parse_output_namespace(ns: str) -> tuple[str, int] | None:
    """``(source namespace, mode)`` of a ``predicted_paths`` marker namespace (mode -1 = fallback); None if not ours."""
    if not ns.startswith("stgnit/"):
        return None
    source, _, last = ns[len("stgnit/"):].rpartition("/")
    if last == "fallback":
        return source, -1
    if last.startswith("mode") and last[4:].isdigit():
        return source, int(last[4:])
    return None


def predicted_paths_message(result: TickResult, lifetime_ns: int) -> MarkerArray:
    """The model's paths and the fallbacks of one tick, as RViz markers.

    Identity: each marker is named by its track's source (tracker) identity: ns ``stgnit/<source ns>/mode<k>``
    or ``stgnit/<source ns>/fallback``, id = the source id, so two trackers that both number from 1 do not
    replace each other's markers (the cloud and the typed output carry the output ``track_id``).

    Model: one LINE_STRIP per track and mode (12 points: point ``j`` is the position at ``header.stamp + (j + 1) *
    0.4 s``), coloured by the mode probability (:func:`probability_colour`). Fallbacks: a LINE_STRIP for constant
    velocity, a flat CYLINDER of diameter ``2 * fallback_radius`` at the last position for a stationary one.
    Tracks withdrawn since the previous tick get DELETE markers in every namespace of their source; a fallback
    track gets DELETEs in its mode namespaces (a track the model stops predicting keeps no stale model path; the
    other way round, its fallback marker goes with ``lifetime_ns``). ``lifetime_ns`` removes everything if the
    node stops.

    For speed (a tick builds K x P markers) the markers of one mode are shallow copies of one template: they
    share their header, pose, scale and lifetime objects (read-only use, as in publishing, is unaffected).
    """
    header = Header(frame_id=result.frame_id, stamp=ns_to_stamp(result.stamp_ns))
    lifetime = ns_to_duration(lifetime_ns)
    markers = []
    n_modes = result.paths.shape[0]
    ids = [int(i) for i in result.ids.tolist()]
    sources = [str(n) for n in np.asarray(result.namespaces, dtype=object).tolist()]
    withdrawn = list(zip([str(n) for n in np.asarray(result.withdrawn_namespaces, dtype=object).tolist()],
                         [int(i) for i in result.withdrawn_ids.tolist()]))
    fb_ids, fb_paths, fb_source, fb_radius = fallbacks(result)
    fb_keys = list(zip([str(n) for n in np.asarray(result.fallback_namespaces, dtype=object).reshape(-1).tolist()],
                       [int(i) for i in fb_ids.tolist()]))
    xy = result.paths.transpose(0, 2, 1, 3).tolist()  # [K][P][T][2] Python floats
    colours = probability_colour(mode_probabilities(result)).tolist()  # [K][P][4]
    names: dict[tuple[str, int], str] = {}

    def name(source_ns: str, mode: int) -> str:
        key = (source_ns, mode)
        if key not in names:
            names[key] = fallback_namespace(source_ns) if mode < 0 else path_namespace(source_ns, mode)
        return names[key]

    def deletes(mode: int, keys: list[tuple[str, int]]) -> None:
        gone = Marker(header=header, ns="", id=0, action=DELETE)
        for source_ns, track_id in keys:
            m = marker_copy(gone)
            m.ns = name(source_ns, mode)
            m.id = track_id
            markers.append(m)

    for k in range(n_modes):
        template = Marker(header=header, ns="", id=0, type=LINE_STRIP, action=ADD, lifetime=lifetime)
        template.pose.orientation.w = 1.0
        template.scale.x = PATH_WIDTH_M
        for track_id, source_ns, path, (r, g, b, a) in zip(ids, sources, xy[k], colours[k]):
            m = marker_copy(template)
            m.ns = name(source_ns, k)
            m.id = track_id
            m.color = ColorRGBA(r=r, g=g, b=b, a=a)
            m.points = ground_points(path)
            markers.append(m)
        deletes(k, withdrawn + fb_keys)
    colour = ColorRGBA(r=FALLBACK_COLOUR[0], g=FALLBACK_COLOUR[1], b=FALLBACK_COLOUR[2], a=FALLBACK_COLOUR[3])
    line = Marker(header=header, ns="", id=0, type=LINE_STRIP, action=ADD, lifetime=lifetime, color=colour)
    line.pose.orientation.w = 1.0
    line.scale.x = PATH_WIDTH_M
    disc = Marker(header=header, ns="", id=0, type=CYLINDER, action=ADD, lifetime=lifetime, color=colour)
    fb_xy = fb_paths.transpose(1, 0, 2).tolist()  # [F][T][2]
    for (source_ns, track_id), path, source, radius in zip(fb_keys, fb_xy, fb_source.tolist(), fb_radius.tolist()):
        if source == SOURCE_FALLBACK_STATIONARY:
            m = marker_copy(disc)
            m.pose = Pose(position=Point(x=path[0][0], y=path[0][1], z=FALLBACK_DISC_HEIGHT_M / 2), orientation=Quaternion(w=1.0))
            m.scale = Vector3(x=2 * radius, y=2 * radius, z=FALLBACK_DISC_HEIGHT_M)
        else:
            m = marker_copy(line)
            m.points = ground_points(path)
        m.ns = name(source_ns, -1)
        m.id = track_id
        markers.append(m)
    deletes(-1, withdrawn)
    return MarkerArray(markers=markers)


def cloud_settings(config: ServiceConfig | None = None) -> dict[str, Any]:
    """The ``cloud_*`` fields of ``config`` (None = the defaults), checked."""
    config = config if config is not None else ServiceConfig()
    values = {name: getattr(config, name) for name in _CLOUD_FIELDS}
    if values["cloud_modes"] not in CLOUD_MODES:
        raise ValueError(f"cloud_modes = {values['cloud_modes']!r} is not one of {', '.join(CLOUD_MODES)}")
    return values


def predicted_points(result: TickResult, config: ServiceConfig | None = None) -> np.ndarray:
    """Structured points (:data:`POINT_DTYPE`) of the model's paths and the fallbacks, shaped by ``config``'s ``cloud_*``.

    - ``cloud_horizon_s``: future steps with ``t <= cloud_horizon_s`` (at least the first);
    - ``cloud_modes``: ``all`` published modes, ``top1`` (mode 0: the single guess, or the most likely), or ``above``: modes with
      probability >= ``cloud_min_probability``, and always each track's mode 0 (nobody leaves the cloud);
    - ``cloud_z_m``: every point's height (inside the costmap's height band);
    - ``cloud_inflation_m`` > 0: each point also gets a ring of ``RING_POINTS`` points at that radius; stationary
      fallbacks get one at ``max(cloud_inflation_m, fallback_radius)`` in any case.

    Fallbacks have one path: mode 0, probability 1, ``source`` 1 (constant velocity) or 2 (stationary).
    Order: model points (mode, then track, then time), fallback points (track, time), then the rings.
    """
    shape = cloud_settings(config)
    n_modes, t_pred, n_tracks, _ = result.paths.shape
    steps = int(np.clip(np.floor(shape["cloud_horizon_s"] / STEP_S + 1e-6), 1, t_pred))
    t = (np.arange(1, steps + 1) * STEP_S).astype(np.float32)
    prob = mode_probabilities(result)  # [K, P]
    rank = np.arange(n_modes)[:, None]
    keep = {"all": np.ones((n_modes, n_tracks), dtype=bool), "top1": np.broadcast_to(rank == 0, (n_modes, n_tracks)),
            "above": (prob >= shape["cloud_min_probability"]) | (rank == 0)}[shape["cloud_modes"]]
    kk, pp = np.nonzero(keep)  # mode-major, then track
    model = np.zeros((len(kk), steps), dtype=POINT_DTYPE)
    xy = result.paths[kk, :steps, pp]  # [M, S, 2]
    model["x"], model["y"], model["t"] = xy[..., 0], xy[..., 1], t[None]
    model["probability"] = prob[kk, pp][:, None]
    model["track_id"] = np.asarray(result.output_ids, dtype=np.int64).astype(np.uint32)[pp][:, None]
    model["mode"] = kk.astype(np.uint8)[:, None]
    model["source"] = SOURCE_MODEL
    fb_ids, fb_paths, fb_source, fb_radius = fallbacks(result)
    fb = np.zeros((len(fb_ids), steps), dtype=POINT_DTYPE)
    fb_xy = fb_paths[:steps].transpose(1, 0, 2)  # [F, S, 2]
    fb["x"], fb["y"], fb["t"], fb["probability"] = fb_xy[..., 0], fb_xy[..., 1], t[None], 1.0
    fb["track_id"] = np.asarray(result.fallback_output_ids, dtype=np.int64).astype(np.uint32).reshape(-1)[:, None]
    fb["source"] = fb_source[:, None]
    inflation = shape["cloud_inflation_m"]
    radius = np.concatenate([
        np.full(model.size, inflation),
        np.repeat(np.where(fb_source == SOURCE_FALLBACK_STATIONARY, np.maximum(inflation, fb_radius), inflation), steps),
    ])
    ringed = np.flatnonzero(radius > 0)
    out = np.empty(model.size + fb.size + len(ringed) * RING_POINTS, dtype=POINT_DTYPE)  # (np.concatenate would repack the fields)
    centres = out[: model.size + fb.size]
    centres[: model.size], centres[model.size :] = model.reshape(-1), fb.reshape(-1)
    if len(ringed):
        angles = np.arange(RING_POINTS) * (2 * np.pi / RING_POINTS)
        ring = out[len(centres) :].reshape(len(ringed), RING_POINTS)
        ring[:] = centres[ringed][:, None]
        ring["x"] = centres["x"][ringed, None] + radius[ringed, None] * np.cos(angles)[None]
        ring["y"] = centres["y"][ringed, None] + radius[ringed, None] * np.sin(angles)[None]
    out["z"] = shape["cloud_z_m"]
    return out


def predicted_points_message(result: TickResult, config: ServiceConfig | None = None) -> PointCloud2:
    """``sensor_msgs/PointCloud2`` of :func:`predicted_points` (a Nav2 observation source as is).

    ``header.frame_id`` = ``result.frame_id`` (the global frame, also for an empty cloud), ``header.stamp`` =
    the prediction stamp; height 1, dense, little endian, ``row_step = point_step * width``.
    """
    return points_message(predicted_points(result, config), result.frame_id, result.stamp_ns)


def empty_cloud_message(frame_id: str, stamp_ns: int) -> PointCloud2:
    """An empty ``predicted_points`` (the layout of :data:`POINT_DTYPE`, no points): published when the node stops
    predicting, so a costmap source's last cloud holds nobody."""
    return points_message(np.zeros(0, dtype=POINT_DTYPE), frame_id, stamp_ns)


def points_message(pts: np.ndarray, frame_id: str, stamp_ns: int) -> PointCloud2:
    """``sensor_msgs/PointCloud2`` of the structured points ``pts`` (:data:`POINT_DTYPE`)."""
    fields = [PointField(name=name, offset=POINT_DTYPE.fields[name][1], datatype=dt, count=1) for name, dt in _POINT_FIELDS]
    return PointCloud2(
        header=Header(frame_id=frame_id, stamp=ns_to_stamp(stamp_ns)),
        height=1,
        width=len(pts),
        fields=fields,
        is_bigendian=False,
        point_step=POINT_DTYPE.itemsize,
        row_step=POINT_DTYPE.itemsize * len(pts),
        data=array.array("B", pts.tobytes()),
        is_dense=True,
    )


def predicted_cost_message(result: TickResult, config: ServiceConfig | None = None) -> OccupancyGrid:
    """``nav_msgs/OccupancyGrid`` ``predicted_costmap``: the graded predicted cost of one tick (``core/cost_grid.py``),
    in ``result.frame_id`` (global_frame) at the prediction stamp; 0 = free, up to ``cost_grid_max_value``."""
    grid = tick_cost_grid(result, config if config is not None else ServiceConfig())
    return cost_grid_message(grid, result.stamp_ns, result.frame_id)


def cost_grid_message(grid: CostGrid, stamp_ns: int, frame_id: str) -> OccupancyGrid:
    """:class:`~stgnit_ros.core.cost_grid.CostGrid` -> ``nav_msgs/OccupancyGrid`` (row-major from the origin cell)."""
    msg = OccupancyGrid()
    msg.header = Header(frame_id=frame_id, stamp=ns_to_stamp(stamp_ns))
    height, width = grid.values.shape
    msg.info.map_load_time = ns_to_stamp(stamp_ns)
    msg.info.resolution = float(grid.resolution)
    msg.info.width, msg.info.height = int(width), int(height)
    msg.info.origin.position.x, msg.info.origin.position.y = (float(v) for v in grid.origin)
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array("b", np.ascontiguousarray(grid.values, dtype=np.int8).tobytes())
    return msg


def empty_cost_message(stamp_ns: int, frame_id: str, like: Any = None) -> OccupancyGrid:
    """A free ``predicted_costmap`` (published when the node stops predicting): the geometry of ``like`` (the last grid
    published) if given, else one cell at the origin."""
    if like is None:
        return cost_grid_message(CostGrid(np.zeros((1, 1), dtype=np.int8), np.zeros(2), 0.1), stamp_ns, frame_id)
    msg = copy.deepcopy(like)
    msg.header = Header(frame_id=frame_id, stamp=ns_to_stamp(stamp_ns))
    msg.data = array.array("b", bytes(len(like.data)))
    return msg


def cloud_points(msg: Any) -> np.ndarray:
    """Decode a little-endian ``PointCloud2`` into a structured array (one field per PointField)."""
    dtype = np.dtype(
        {"names": [f.name for f in msg.fields], "formats": [_POINT_FIELD_TYPES[f.datatype] for f in msg.fields],
         "offsets": [f.offset for f in msg.fields], "itemsize": msg.point_step}
    )
    return np.frombuffer(bytes(msg.data), dtype=dtype, count=msg.width * msg.height)


def path_markers_to_arrays(msg: Any, source_ns: str | None = None) -> dict[tuple[int, int], np.ndarray]:
    """Read ``predicted_paths`` back: ``{(mode, source id): [T_PRED, 2]}`` of its model ADD markers (of the source
    namespace ``source_ns``; None = every namespace, where two trackers' equal ids would collide)."""
    out = {}
    for m in msg.markers:
        parsed = parse_output_namespace(str(m.ns)) if m.action == ADD else None
        if parsed is not None and parsed[1] >= 0 and (source_ns is None or parsed[0] == source_ns):
            out[(parsed[1], int(m.id))] = np.array([[p.x, p.y] for p in m.points], dtype=np.float64)
    return out


def path_markers_by_source(msg: Any) -> dict[tuple[str, int, int], np.ndarray]:
    """``{(source namespace, source id, mode): [T_PRED, 2]}`` of the model ADD markers of ``predicted_paths``."""
    out = {}
    for m in msg.markers:
        parsed = parse_output_namespace(str(m.ns)) if m.action == ADD else None
        if parsed is not None and parsed[1] >= 0:
            out[(parsed[0], int(m.id), parsed[1])] = np.array([[p.x, p.y] for p in m.points], dtype=np.float64)
    return out


def diagnostics_message(health: Health, stamp_ns: int, name: str, warn: str = "") -> DiagnosticArray:
    """``diagnostic_msgs/DiagnosticArray`` with one status; WARN with message ``warn`` if given."""
    values = {
        "tracks held": health.tracks_held,
        "tracks predicted": health.tracks_predicted,
        "tracks waiting for the condition": health.tracks_waiting,
        "obstacle nodes used": health.obstacle_nodes,
        "callback latency p50 (ms)": f"{health.latency_p50_ms:.1f}",
        "callback latency p99 (ms)": f"{health.latency_p99_ms:.1f}",
        "deadline misses": health.deadline_misses,
        "ticks": health.ticks,
        "map": health.map_state,
        "tracks with a fallback path": health.tracks_fallback,
        "missed ticks": health.missed_ticks,
        "input lag (ms)": "n/a" if not np.isfinite(health.input_lag_ms) else f"{health.input_lag_ms:.1f}",
        "scene groups": health.scene_groups,
        "global frame": health.global_frame,
        "modes": mode_order(health.ranked, health.guess_first),
    }
    values.update({f"dropped: {k}": v for k, v in health.dropped.items()})
    values.update({f"skipped: {k}": v for k, v in health.skipped.items()})
    status = DiagnosticStatus(
        level=DiagnosticStatus.WARN if warn else DiagnosticStatus.OK,
        name=f"{name}: prediction",
        message=warn or f"predicting {health.tracks_predicted} of {health.tracks_held} tracks",
        hardware_id=name,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
    )
    return DiagnosticArray(header=Header(stamp=ns_to_stamp(stamp_ns)), status=[status])


def clock_message(stamp_ns: int) -> Clock:
    return Clock(clock=ns_to_stamp(stamp_ns))
