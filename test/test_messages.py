"""Message <-> array conversion: MarkerArray rules, OccupancyGrid validation, the three outputs."""

from __future__ import annotations

import array

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import PointField
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.service import BadMessage, Health, TickResult
from stgnit_ros.ros.messages import (
    cloud_points,
    diagnostics_message,
    occupancy_grid_message,
    occupancy_map_from_grid,
    path_markers_to_arrays,
    predicted_paths_message,
    predicted_points_message,
    stamp_to_ns,
    track_markers_message,
    track_update_from_markers,
)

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


def tick_result(n_modes: int = 3, ids=(4, 9)) -> TickResult:
    rng = np.random.default_rng(1)
    p = len(ids)
    return TickResult(
        stamp_ns=42_400_000_000, frame_id="map", ids=np.array(ids, dtype=np.int64), namespaces=np.array(["people"] * p, dtype=object),
        paths=rng.normal(size=(n_modes, 12, p, 2)), incomplete=np.zeros(p, bool), scene_ids=np.array(ids, dtype=np.int64),
        scene_namespaces=np.array(["people"] * p, dtype=object), history=rng.normal(size=(8, p, 2)), predicted=np.ones(p, bool),
        obstacles=np.zeros((0, 2)), first_pass_only=True, withdrawn_ids=np.array([2], dtype=np.int64),
    )


def test_predicted_paths_message() -> None:
    result = tick_result()
    msg = predicted_paths_message(result, lifetime_ns=1_000_000_000)
    adds = [m for m in msg.markers if m.action == Marker.ADD]
    deletes = [m for m in msg.markers if m.action == Marker.DELETE]
    assert len(adds) == 6 and all(m.type == Marker.LINE_STRIP and len(m.points) == 12 for m in adds)
    assert {(m.ns, m.id) for m in adds} == {(f"stgnit/mode{k}", i) for k in range(3) for i in (4, 9)}
    assert {(m.ns, m.id) for m in deletes} == {(f"stgnit/mode{k}", 2) for k in range(3)}
    assert all(m.header.frame_id == "map" and stamp_to_ns(m.header.stamp) == 42_400_000_000 for m in msg.markers)
    assert all(m.lifetime.sec == 1 for m in adds)
    alphas = [next(m.color.a for m in adds if m.ns == f"stgnit/mode{k}") for k in range(3)]
    assert alphas[0] == 1.0 and alphas[0] > alphas[1] > alphas[2] > 0
    back = path_markers_to_arrays(msg)
    for k in range(3):
        for p, i in enumerate((4, 9)):
            np.testing.assert_array_equal(back[(k, i)], result.paths[k, :, p])


def test_predicted_points_cloud() -> None:
    result = tick_result(n_modes=2)
    msg = predicted_points_message(result)
    assert [(f.name, f.datatype) for f in msg.fields] == [
        ("x", PointField.FLOAT32), ("y", PointField.FLOAT32), ("z", PointField.FLOAT32), ("t", PointField.FLOAT32),
        ("track_id", PointField.UINT32), ("mode", PointField.UINT8),
    ]
    assert msg.height == 1 and msg.width == 2 * 2 * 12 and msg.row_step == msg.width * msg.point_step and not msg.is_bigendian
    pts = cloud_points(msg)
    assert np.all(pts["z"] == 0)
    for k in range(2):
        for p, i in enumerate((4, 9)):
            sel = pts[(pts["mode"] == k) & (pts["track_id"] == i)]
            np.testing.assert_allclose(np.stack([sel["x"], sel["y"]], 1), result.paths[k, :, p], rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(sel["t"], 0.4 * np.arange(1, 13), rtol=1e-6)
    empty = predicted_points_message(tick_result(ids=()))
    assert empty.width == 0 and len(cloud_points(empty)) == 0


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
