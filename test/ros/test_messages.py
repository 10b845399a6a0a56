"""Message <-> array conversion: MarkerArray rules, OccupancyGrid validation, the three outputs."""

from __future__ import annotations

import array
import dataclasses
import struct

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import PointField
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.service import BadMessage, Health, ServiceConfig, TickResult
from stgnit_ros.ros.diagnostics import diagnostics_message
from stgnit_ros.ros.messages import (
    occupancy_grid_message,
    occupancy_map_from_grid,
    stamp_to_ns,
    track_markers_message,
    track_update_from_markers,
)
from stgnit_ros.ros.path_markers import path_markers_to_arrays, predicted_paths_message
from stgnit_ros.ros.point_cloud import cloud_points, predicted_points_message

STORE = get_typestore(Stores.ROS2_JAZZY)


def as_rosbags(msg, msgtype: str):
    """The same message as rosbags deserializes it from a bag."""
    return STORE.deserialize_cdr(serialize_message(msg), msgtype)


def marker(ns: str, mid: int, mtype: int = Marker.CYLINDER, action: int = Marker.ADD, x: float = 0.0, y: float = 0.0,
           stamp_ns: int = 5_000_000_000, frame: str = "map") -> Marker:
    m = Marker(ns=ns, id=mid, type=mtype, action=action)
    m.header.frame_id = frame
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    m.pose.position.x, m.pose.position.y = x, y
    return m


def tracker_array() -> MarkerArray:
    return MarkerArray(markers=[
        marker("people", 1, Marker.CYLINDER, x=1.0, y=2.0),
        marker("people", 2, Marker.SPHERE, x=3.0, y=4.0),
        marker("people", 3, Marker.CUBE, x=5.0, y=6.0, stamp_ns=5_100_000_000),
        marker("people", 4, Marker.MESH_RESOURCE, x=7.0, y=8.0),
        marker("labels", 1, Marker.TEXT_VIEW_FACING, x=1.0, y=2.0),
        marker("people", 101, Marker.ARROW, x=1.0, y=2.0),
        marker("people", 5, Marker.CYLINDER, action=Marker.DELETE),
        marker("people", 6, Marker.CYLINDER, action=7),
        marker("people", 2, Marker.SPHERE, x=3.5, y=4.5),  # a later marker of the same key wins
    ])


@pytest.mark.parametrize("flavour", ["rclpy", "rosbags"])
def test_marker_array_rules(flavour: str) -> None:
    msg = tracker_array()
    if flavour == "rosbags":
        msg = as_rosbags(msg, "visualization_msgs/msg/MarkerArray")
    update = track_update_from_markers(msg)
    assert update.keys == [("people", 1), ("people", 2), ("people", 3), ("people", 4)]
    np.testing.assert_array_equal(update.positions, [[1, 2], [3.5, 4.5], [5, 6], [7, 8]])
    assert update.stamps_ns.tolist() == [5_000_000_000, 5_000_000_000, 5_100_000_000, 5_000_000_000]
    assert update.frame_ids == ["map"] * 4
    assert update.ended == [("people", 5)]
    assert not update.clear
    assert update.dropped == {"unknown_action": 1}
    assert update.skipped == {"not_body_marker": 2, "duplicate_marker": 1}


def test_namespace_selection() -> None:
    update = track_update_from_markers(tracker_array(), ["labels"])
    assert update.keys == [] and update.skipped == {"namespace_not_selected": 8, "not_body_marker": 1}
    update = track_update_from_markers(tracker_array(), ["people"])
    assert len(update.keys) == 4 and update.skipped["namespace_not_selected"] == 1


def test_deleteall_forgets_all_but_what_the_array_adds_again() -> None:
    msg = MarkerArray(markers=[
        marker("people", 1, x=1.0),
        marker("people", 9, action=Marker.DELETE),
        marker("", 0, action=Marker.DELETEALL),
        marker("people", 2, x=2.0),
        marker("people", 3, action=Marker.DELETE),
        marker("people", 3, x=3.0),  # deleted, then added again: observed
    ])
    update = track_update_from_markers(msg)
    assert update.clear and update.keys == [("people", 2), ("people", 3)] and update.ended == []


def test_empty_array_is_counted() -> None:
    update = track_update_from_markers(MarkerArray())
    assert update.keys == [] and update.dropped == {"empty_array": 1}


def test_track_markers_round_trip() -> None:
    ids, pos = np.array([3, 7]), np.array([[1.5, -2.0], [0.25, 4.0]])
    msg = track_markers_message(ids, pos, "odom", 12_345_000_000, "peds")
    assert all(m.type == Marker.CYLINDER and m.ns == "peds" for m in msg.markers)
    update = track_update_from_markers(msg)
    assert update.keys == [("peds", 3), ("peds", 7)]
    np.testing.assert_array_equal(update.positions, pos)
    assert set(update.stamps_ns.tolist()) == {12_345_000_000} and set(update.frame_ids) == {"odom"}


def grid_message(values: np.ndarray, resolution: float = 0.5, origin=(-1.0, 2.0), frame: str = "map") -> OccupancyGrid:
    msg = OccupancyGrid()
    msg.header.frame_id = frame
    msg.info.height, msg.info.width = values.shape
    msg.info.resolution = resolution
    msg.info.origin.position.x, msg.info.origin.position.y = origin
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array("b", values.astype(np.int8).tobytes())
    return msg


@pytest.mark.parametrize("flavour", ["rclpy", "rosbags"])
def test_occupancy_grid_layout_and_threshold(flavour: str) -> None:
    values = np.zeros((4, 6), dtype=np.int8)
    values[1, 4] = 100  # row 1 (y), column 4 (x)
    values[2, 0] = 65
    values[3, 5] = 64
    values[0, 0] = -1
    msg = grid_message(values)
    if flavour == "rosbags":
        msg = as_rosbags(msg, "nav_msgs/msg/OccupancyGrid")
    grid = occupancy_map_from_grid(msg, occupied_threshold=65)
    assert grid.frame_id == "map" and grid.occupied.shape == (4, 6)
    assert grid.occupied.sum() == 2
    # cell (row 1, col 4) spans x in [-1 + 2.0, -1 + 2.5], y in [2 + 0.5, 2 + 1.0]
    assert grid.contains_occupied(np.array([[1.25, 2.75], [-0.75, 3.25]])).tolist() == [True, True]
    assert grid.contains_occupied(np.array([[1.75, 3.75], [-0.75, 2.25]])).tolist() == [False, False]  # 64 and unknown are free


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (lambda m: setattr(m.info, "width", 7), "map_size_mismatch"),
        (lambda m: setattr(m.info, "resolution", 0.0), "map_bad_resolution"),
        (lambda m: setattr(m.info, "resolution", -0.1), "map_bad_resolution"),
        (lambda m: setattr(m.info.origin.orientation, "z", 0.3), "map_rotated"),
        (lambda m: setattr(m.info.origin.position, "x", float("nan")), "map_bad_origin"),
        (lambda m: setattr(m.header, "frame_id", ""), "map_empty_frame_id"),
    ],
)
def test_bad_grids_raise_bad_message(edit, reason: str) -> None:
    msg = grid_message(np.zeros((4, 6)))
    edit(msg)
    with pytest.raises(BadMessage) as info:
        occupancy_map_from_grid(msg)
    assert info.value.reason == reason


def test_occupancy_grid_message_round_trip() -> None:
    occupied = np.random.default_rng(0).random((30, 40)) < 0.2
    grid = OccupancyMap(occupied, 0.05, np.array([3.0, -4.0]), "map")
    msg = occupancy_grid_message(grid, 7_000_000_000)
    assert set(np.frombuffer(msg.data, np.int8).tolist()) == {0, 100}
    back = occupancy_map_from_grid(msg)
    np.testing.assert_array_equal(back.occupied, occupied)
    np.testing.assert_allclose(back.origin, grid.origin)
    assert stamp_to_ns(msg.header.stamp) == 7_000_000_000


def tick_result(n_modes: int = 3, ids=(4, 9), probabilities=None, fallback=(), frame: str = "map") -> TickResult:
    """A TickResult of ``ids`` (random paths) and the ``fallback`` tracks ``[(id, kind, [12, 2] path, radius)]``."""
    rng = np.random.default_rng(1)
    p = len(ids)
    values = dict(
        stamp_ns=42_400_000_000, frame_id=frame, ids=np.array(ids, dtype=np.int64), namespaces=np.array(["people"] * p, dtype=object),
        paths=rng.normal(size=(n_modes, 12, p, 2)), incomplete=np.zeros(p, bool), scene_ids=np.array(ids, dtype=np.int64),
        scene_namespaces=np.array(["people"] * p, dtype=object), history=rng.normal(size=(8, p, 2)), predicted=np.ones(p, bool),
        obstacles=np.zeros((0, 2)), first_pass_only=True, withdrawn_ids=np.array([2], dtype=np.int64),
        probabilities=np.full((n_modes, p), 1.0 / n_modes) if probabilities is None else np.asarray(probabilities, dtype=np.float64),
        ranked=probabilities is not None,
        fallback_ids=np.array([f[0] for f in fallback], dtype=np.int64),
        fallback_namespaces=np.array(["people"] * len(fallback), dtype=object),
        fallback_paths=np.stack([np.asarray(f[2], dtype=np.float64) for f in fallback], axis=1) if fallback else np.zeros((12, 0, 2)),
        fallback_kind=np.array([f[1] for f in fallback], dtype=object),
        fallback_radius=np.array([f[3] for f in fallback], dtype=np.float64),
    )
    return TickResult(**values)


def cloud_config(**values) -> ServiceConfig:
    """The default ServiceConfig with the cloud fields ``values``."""
    return dataclasses.replace(ServiceConfig(), **values)


CV_PATH = np.stack([1.0 + 0.4 * np.arange(1, 13), np.full(12, -2.0)], axis=1)  # walking +x at 1 m/s
STILL_PATH = np.tile([[5.0, 5.0]], (12, 1))


def test_predicted_paths_message() -> None:
    result = tick_result()
    msg = predicted_paths_message(result, lifetime_ns=1_000_000_000)
    adds = [m for m in msg.markers if m.action == Marker.ADD]
    deletes = [m for m in msg.markers if m.action == Marker.DELETE]
    assert len(adds) == 6 and all(m.type == Marker.LINE_STRIP and len(m.points) == 12 for m in adds)
    assert {(m.ns, m.id) for m in adds} == {(f"stgnit/people/mode{k}", i) for k in range(3) for i in (4, 9)}
    # withdrawn track 2 goes from every namespace; tracks that are published get no DELETE
    assert {(m.ns, m.id) for m in deletes} == {(f"stgnit/people/mode{k}", 2) for k in range(3)} | {("stgnit/people/fallback", 2)}
    assert all(m.header.frame_id == "map" and stamp_to_ns(m.header.stamp) == 42_400_000_000 for m in msg.markers)
    assert all(m.lifetime.sec == 1 for m in adds)
    back = path_markers_to_arrays(msg)
    for k in range(3):
        for p, i in enumerate((4, 9)):
            np.testing.assert_array_equal(back[(k, i)], result.paths[k, :, p])


def test_fast_builders_equal_the_generated_constructors() -> None:
    """``ground_points`` / ``marker_copy`` (built from slots) equal ``Point(x=, y=)`` / ``copy.copy``, and a whole
    ``predicted_paths`` array equals one built with the constructors, before and after a serialization round trip
    (bytes are not compared: the CDR alignment padding is not initialised)."""
    import copy

    from geometry_msgs.msg import Point
    from rclpy.serialization import deserialize_message

    from stgnit_ros.ros import messages

    def wire(msg):
        return deserialize_message(serialize_message(msg), type(msg))

    assert messages._FAST_MESSAGES  # the rosidl slot layout is what the fast builders expect
    xy = [[0.5, -1.25], [1e-9, 3.0], [-7.0, 0.0]]
    fast, plain = messages.ground_points(xy), [Point(x=x, y=y) for x, y in xy]
    assert fast == plain and all(wire(a) == b for a, b in zip(fast, plain))
    template = Marker(ns="stgnit/mode0", id=3, type=Marker.LINE_STRIP, points=plain)
    template.scale.x = 0.06
    dup = messages.marker_copy(template)
    assert dup == copy.copy(template) and dup is not template and dup.header is template.header
    dup.id = 4
    assert template.id == 3
    result = tick_result(fallback=[(21, "cv", CV_PATH, 0.0), (22, "stationary", STILL_PATH, 0.5)])
    msg = predicted_paths_message(result, 1_000_000_000)
    try:
        messages._FAST_MESSAGES = False
        slow = predicted_paths_message(result, 1_000_000_000)
    finally:
        messages._FAST_MESSAGES = True
    assert msg == slow and wire(msg) == wire(slow)  # (colours are float32 on the wire)


def test_marker_colour_follows_the_mode_probability() -> None:
    uniform = predicted_paths_message(tick_result(), 1_000_000_000)
    alphas = {m.color.a for m in uniform.markers if m.action == Marker.ADD}
    assert len(alphas) == 1  # unranked: 1/K each, every mode drawn alike
    prob = np.array([[0.7, 0.4], [0.2, 0.35], [0.1, 0.25]])
    ranked = predicted_paths_message(tick_result(probabilities=prob), 1_000_000_000)
    colour = {(m.ns, m.id): m.color for m in ranked.markers if m.action == Marker.ADD}
    for p, i in enumerate((4, 9)):
        a = [colour[(f"stgnit/people/mode{k}", i)].a for k in range(3)]
        g = [colour[(f"stgnit/people/mode{k}", i)].g for k in range(3)]
        assert a[0] > a[1] > a[2] and g[0] < g[1] < g[2]  # likelier: more opaque, redder
        np.testing.assert_allclose(a, 0.3 + 0.7 * prob[:, p], rtol=1e-6)
    assert colour[("stgnit/people/mode0", 4)].a > colour[("stgnit/people/mode0", 9)].a


def test_fallback_markers() -> None:
    result = tick_result(fallback=[(21, "cv", CV_PATH, 0.0), (22, "stationary", STILL_PATH, 0.5)])
    result.withdrawn_ids = np.array([2, 30], dtype=np.int64)
    result.withdrawn_namespaces = np.array(["people", "people"], dtype=object)
    msg = predicted_paths_message(result, 1_000_000_000)
    fb = {m.id: m for m in msg.markers if m.ns == "stgnit/people/fallback" and m.action == Marker.ADD}
    assert set(fb) == {21, 22}
    assert fb[21].type == Marker.LINE_STRIP and [(q.x, q.y) for q in fb[21].points] == [tuple(x) for x in CV_PATH.tolist()]
    disc = fb[22]
    assert disc.type == Marker.CYLINDER and disc.scale.x == disc.scale.y == 1.0 and 0 < disc.scale.z < 0.2
    assert (disc.pose.position.x, disc.pose.position.y) == (5.0, 5.0) and disc.pose.orientation.w == 1.0
    assert all(m.header.frame_id == "map" and m.lifetime.sec == 1 for m in fb.values())
    assert not any("/mode" in m.ns and m.action == Marker.ADD and m.id in (21, 22) for m in msg.markers)
    deletes = {(m.ns, m.id) for m in msg.markers if m.action == Marker.DELETE}
    fbns = "stgnit/people/fallback"
    assert {(fbns, 2), (fbns, 30)} <= deletes and {(f"stgnit/people/mode{k}", i) for k in range(3) for i in (2, 30)} <= deletes
    # a track now a fallback loses its model paths at once; a model-predicted track has no DELETE anywhere
    assert {(f"stgnit/people/mode{k}", i) for k in range(3) for i in (21, 22)} <= deletes
    assert not {(fbns, 21), (fbns, 22)} & deletes and not {i for _, i in deletes} & {4, 9}


def nav2_read_float(msg, name: str) -> np.ndarray:
    """What nav2_costmap_2d's ``PointCloud2ConstIterator<float>(cloud, name)`` reads: the FLOAT32 field ``name`` of every point."""
    (field,) = [f for f in msg.fields if f.name == name]
    assert field.datatype == PointField.FLOAT32 and field.count == 1
    data = bytes(msg.data)
    fmt = ">f" if msg.is_bigendian else "<f"
    return np.array([struct.unpack_from(fmt, data, i * msg.point_step + field.offset)[0] for i in range(msg.width * msg.height)])


@pytest.mark.parametrize("ids", [(4, 9), ()], ids=["tracks", "empty"])
def test_cloud_is_what_the_nav2_observation_buffer_reads(ids) -> None:
    result = tick_result(ids=ids, fallback=[(21, "cv", CV_PATH, 0.0)] if ids else [])
    msg = predicted_points_message(result, cloud_config(cloud_modes="all", cloud_horizon_s=4.8))
    assert msg.header.frame_id == "map" and stamp_to_ns(msg.header.stamp) == result.stamp_ns  # also for an empty cloud
    offsets = {f.name: (f.offset, f.datatype, f.count) for f in msg.fields}
    assert [offsets[c] for c in "xyz"] == [(0, PointField.FLOAT32, 1), (4, PointField.FLOAT32, 1), (8, PointField.FLOAT32, 1)]
    assert msg.height == 1 and msg.is_dense and not msg.is_bigendian
    assert msg.row_step == msg.point_step * msg.width and len(msg.data) == msg.row_step * msg.height
    size = {PointField.FLOAT32: 4, PointField.UINT32: 4, PointField.UINT8: 1}
    assert all(f.offset + size[f.datatype] <= msg.point_step for f in msg.fields)
    assert msg.width == (len(ids) * 3 * 12 + 12 if ids else 0)
    back = as_rosbags(msg, "sensor_msgs/msg/PointCloud2")  # serialises as a valid CDR PointCloud2
    assert back.width == msg.width and back.header.frame_id == "map" and bytes(back.data) == bytes(msg.data)
    x, y, z = (nav2_read_float(msg, c) for c in "xyz")
    assert np.isfinite(np.stack([x, y, z])).all() and (z == 0.5).all()  # cloud_z_m
    if ids:
        expected = np.concatenate([result.paths.transpose(0, 2, 1, 3).reshape(-1, 2), CV_PATH])
        np.testing.assert_allclose(np.stack([x, y], 1), expected, rtol=1e-6, atol=1e-6)


def test_predicted_points_cloud_fields() -> None:
    prob = np.array([[0.6, 0.5], [0.4, 0.5]])
    result = tick_result(n_modes=2, probabilities=prob, fallback=[(21, "cv", CV_PATH, 0.0), (22, "stationary", STILL_PATH, 0.5)])
    msg = predicted_points_message(result, cloud_config(cloud_modes="all", cloud_horizon_s=4.8))
    assert [(f.name, f.datatype) for f in msg.fields] == [
        ("x", PointField.FLOAT32), ("y", PointField.FLOAT32), ("z", PointField.FLOAT32), ("t", PointField.FLOAT32),
        ("probability", PointField.FLOAT32), ("track_id", PointField.UINT32), ("mode", PointField.UINT8), ("source", PointField.UINT8),
    ]
    pts = cloud_points(msg)
    model = pts[pts["source"] == 0]
    assert len(model) == 2 * 2 * 12
    for k in range(2):
        for p, i in enumerate((4, 9)):
            sel = model[(model["mode"] == k) & (model["track_id"] == i)]
            np.testing.assert_allclose(np.stack([sel["x"], sel["y"]], 1), result.paths[k, :, p], rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(sel["t"], 0.4 * np.arange(1, 13), rtol=1e-6)
            np.testing.assert_allclose(sel["probability"], prob[k, p], rtol=1e-6)
    cv = pts[pts["source"] == 1]
    assert set(cv["track_id"].tolist()) == {21} and (cv["mode"] == 0).all() and (cv["probability"] == 1).all()
    np.testing.assert_allclose(np.stack([cv["x"], cv["y"]], 1), CV_PATH, rtol=1e-6)
    still = pts[pts["source"] == 2]
    assert set(still["track_id"].tolist()) == {22}
    dist = np.hypot(still["x"] - 5.0, still["y"] - 5.0)
    assert (np.isclose(dist, 0, atol=1e-6) | np.isclose(dist, 0.5, atol=1e-5)).all()  # the centre and a ring of fallback_radius
    assert (np.isclose(dist, 0.5, atol=1e-5)).sum() == 12 * 8 and (dist < 1e-6).sum() == 12


def test_cloud_horizon() -> None:
    result = tick_result(fallback=[(21, "cv", CV_PATH, 0.0)])
    full = cloud_points(predicted_points_message(result, cloud_config(cloud_horizon_s=4.8, cloud_modes="all")))
    short = cloud_points(predicted_points_message(result, cloud_config(cloud_horizon_s=2.0, cloud_modes="all")))
    assert len(full) == (3 * 2 + 1) * 12 and len(short) == (3 * 2 + 1) * 5
    assert np.isclose(full["t"].max(), 4.8) and np.isclose(short["t"].max(), 2.0)
    np.testing.assert_array_equal(short, full[np.isin(full["t"], short["t"])])  # the same points, cut at the horizon
    assert len(cloud_points(predicted_points_message(result, cloud_config(cloud_horizon_s=0.4, cloud_modes="all")))) == 3 * 2 + 1


def test_cloud_modes() -> None:
    prob = np.array([[0.6, 0.5], [0.3, 0.45], [0.1, 0.05]])
    result = tick_result(probabilities=prob, fallback=[(21, "cv", CV_PATH, 0.0)])

    def modes(**values) -> set[tuple[int, int]]:
        pts = cloud_points(predicted_points_message(result, cloud_config(cloud_horizon_s=4.8, **values)))
        return {(int(i), int(k)) for i, k, s in zip(pts["track_id"], pts["mode"], pts["source"]) if s == 0} | (
            {"fallback"} if (pts["source"] == 1).any() else set())

    assert modes(cloud_modes="all") == {(i, k) for i in (4, 9) for k in range(3)} | {"fallback"}
    assert modes(cloud_modes="top1") == {(4, 0), (9, 0), "fallback"}
    assert modes(cloud_modes="above", cloud_min_probability=0.25) == {(4, 0), (4, 1), (9, 0), (9, 1), "fallback"}
    assert modes(cloud_modes="above", cloud_min_probability=0.55) == {(4, 0), (9, 0), "fallback"}  # 9's best (0.5) stays
    assert modes(cloud_modes="above", cloud_min_probability=0.0) == modes(cloud_modes="all")
    with pytest.raises(ValueError, match="cloud_modes"):
        cloud_config(cloud_modes="best")
    bypassed = cloud_config()
    bypassed.cloud_modes = "best"  # set after validation: the cloud builder still refuses it
    with pytest.raises(ValueError, match="cloud_modes"):
        predicted_points_message(result, bypassed)


def test_cloud_inflation() -> None:
    result = tick_result(ids=(4,), n_modes=1, fallback=[(22, "stationary", STILL_PATH, 0.5)])
    plain = cloud_points(predicted_points_message(result, cloud_config(cloud_inflation_m=0.0, cloud_horizon_s=4.8)))
    assert len(plain) == 12 + 12 * 9  # the stationary fallback is ringed at its radius anyway
    wide = cloud_points(predicted_points_message(result, cloud_config(cloud_inflation_m=0.8, cloud_horizon_s=4.8)))
    assert len(wide) == 24 * 9
    model = wide[wide["source"] == 0]
    centres = result.paths[0, :, 0]
    for j in range(12):
        sel = model[np.isclose(model["t"], 0.4 * (j + 1))]
        dist = np.hypot(sel["x"] - centres[j, 0], sel["y"] - centres[j, 1])
        assert np.isclose(np.sort(dist), [0] + [0.8] * 8, atol=1e-5).all()
        assert (sel["track_id"] == 4).all() and (sel["probability"] == 1).all()
    still = wide[wide["source"] == 2]
    assert np.isclose(np.hypot(still["x"] - 5, still["y"] - 5).max(), 0.8, atol=1e-5)  # max(inflation, radius)


def test_diagnostics_message() -> None:
    health = Health(tracks_held=5, tracks_predicted=3, tracks_waiting=2, obstacle_nodes=7, latency_p50_ms=12.5, latency_p99_ms=30.0,
                    deadline_misses=1, ticks=10, map_state="100x80 in 'map'", dropped={"non_finite_position": 2}, skipped={})
    msg = diagnostics_message(health, 1_000_000_000, "stgnit_predictor", warn="1 deadline misses")
    (status,) = msg.status
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.WARN and status.message == "1 deadline misses"
    assert values["tracks held"] == "5" and values["tracks predicted"] == "3" and values["tracks waiting for the condition"] == "2"
    assert values["obstacle nodes used"] == "7" and values["callback latency p99 (ms)"] == "30.0" and values["deadline misses"] == "1"
    assert values["dropped: non_finite_position"] == "2"
    assert diagnostics_message(health, 0, "x").status[0].level == DiagnosticStatus.OK


def test_diagnostics_show_fallbacks_lag_frame_and_ranking() -> None:
    base = dict(tracks_held=6, tracks_predicted=3, tracks_waiting=3, obstacle_nodes=0, latency_p50_ms=1.0, latency_p99_ms=2.0,
                deadline_misses=2, ticks=9, map_state="none", dropped={}, skipped={})
    health = Health(**base, tracks_fallback=3, input_lag_ms=640.0, missed_ticks=2, scene_groups=2, global_frame="odom", ranked=False)
    values = {kv.key: kv.value for kv in diagnostics_message(health, 0, "n").status[0].values}
    assert values["tracks with a fallback path"] == "3" and values["missed ticks"] == "2" and values["input lag (ms)"] == "640.0"
    assert values["global frame"] == "odom" and values["scene groups"] == "2" and values["modes"].startswith("unranked")
    ranked = Health(**base, ranked=True, input_lag_ms=float("nan"))
    values = {kv.key: kv.value for kv in diagnostics_message(ranked, 0, "n").status[0].values}
    assert values["modes"].startswith("ranked") and values["input lag (ms)"] == "n/a"
    assert "most probable" in values["modes"]
    guess = Health(**base, ranked=True, guess_first=True)
    values = {kv.key: kv.value for kv in diagnostics_message(guess, 0, "n").status[0].values}
    assert values["modes"].startswith("ranked, single guess first")
