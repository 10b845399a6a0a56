"""Frames: the transform maths against hand-computed cases, per-marker frame checks, trackers and maps in
other frames (with a transform source and without), outputs always in ``global_frame``.

The robot cases drive the node's own callbacks (``PredictorCallbacks``) with real MarkerArrays; the
transform source is a plain function of ``(target, source, stamp)``, as the node's tf2 lookup is.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.core.health import WARN_THROTTLE_S
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.service import PredictionService, ServiceConfig
from stgnit_ros.core.transforms import Transform2D, transform_grid
from stgnit_ros.ros.callbacks import PredictorCallbacks
from stgnit_ros.ros.messages import track_markers_message
from test.conftest import LogRecorder as Log

NOW = 1_000_000_000_000
PERIOD = 400_000_000
DELAY = 100_000_000
#: odom -> map of the robot cases: 90 degrees and (4, -2) m.
ODOM_IN_MAP = Transform2D("map", "odom", 4.0, -2.0, math.pi / 2)


def static_lookup(target: str, source: str, stamp_ns: int) -> Transform2D | None:
    """A tf tree with one static edge, odom -> map."""
    del stamp_ns
    if (target, source) == ("map", "odom"):
        return ODOM_IN_MAP
    if (target, source) == ("odom", "map"):
        return ODOM_IN_MAP.inverse()
    return None


def callbacks(checkpoint: Path, **overrides) -> tuple[PredictorCallbacks, Log]:
    log = Log()
    service = PredictionService.from_config(ServiceConfig(model_path=str(checkpoint), **overrides), log=log)
    return PredictorCallbacks(service), log


def walkers_in_map(t_ns: int, n: int = 4) -> np.ndarray:
    """``[n, 2]`` map positions of ``n`` walkers at ``t_ns``."""
    t = (t_ns - NOW) / 1e9
    ids = np.arange(n)
    return np.stack([0.9 * t + 2.0 * ids, 0.2 * t - 1.5 * ids], axis=1)


# --- the maths ----------------------------------------------------------------------------------------------------------------------

def test_transform_90_degrees_and_translation_by_hand() -> None:
    s = math.sqrt(0.5)
    tf = Transform2D.from_translation_quaternion("map", "base", 2.0, 3.0, 0.7, 0.0, 0.0, s, s)  # yaw +90 degrees
    assert tf.frame_id == "map" and tf.child_frame_id == "base"
    np.testing.assert_allclose(tf.yaw, math.pi / 2)
    # x axis of base -> +y of map; (1, 0) -> (2, 3) + (0, 1); (0, 1) -> (2, 3) + (-1, 0)
    np.testing.assert_allclose(tf.apply(np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])), [[2.0, 4.0], [1.0, 3.0], [2.0, 3.0]],
                               atol=1e-12)
    back = tf.inverse()
    assert (back.frame_id, back.child_frame_id) == ("base", "map")
    np.testing.assert_allclose(back.apply(np.array([[2.0, 4.0], [1.0, 3.0]])), [[1.0, 0.0], [0.0, 1.0]], atol=1e-12)
    # compose: base -> map after sensor -> base (sensor 1 m ahead of base, turned back by 90 degrees)
    sensor = Transform2D("base", "sensor", 1.0, 0.0, -math.pi / 2)
    both = tf.compose(sensor)
    assert (both.frame_id, both.child_frame_id) == ("map", "sensor")
    np.testing.assert_allclose(both.apply(np.array([[1.0, 0.0]])), tf.apply(sensor.apply(np.array([[1.0, 0.0]]))), atol=1e-12)
    np.testing.assert_allclose(both.apply(np.array([[1.0, 0.0]])), [[3.0, 4.0]], atol=1e-12)  # sensor x = base -y
    with pytest.raises(ValueError, match="compose"):
        sensor.compose(tf)
    with pytest.raises(ValueError, match="quaternion"):
        Transform2D.from_translation_quaternion("map", "base", 0, 0, 0, 0, 0, 0, 0)


def test_grid_turned_90_degrees_by_hand() -> None:
    """A 3 x 2 grid (W x H), 1 m cells, cell (row 0, col 2) occupied (centre (2.5, 0.5)), turned +90 degrees and moved
    by (10, 0): corners (0,0)->(10,0), (3,0)->(10,3), (0,2)->(8,0); the new grid is 2 x 3 from (8, 0), and the centre
    goes to (10 - 0.5, 2.5) = (9.5, 2.5): row 2, col 1."""
    occupied = np.zeros((2, 3), dtype=bool)
    occupied[0, 2] = True
    grid = OccupancyMap(occupied, 1.0, np.array([0.0, 0.0]), "odom")
    out = transform_grid(grid, Transform2D("map", "odom", 10.0, 0.0, math.pi / 2))
    assert out.frame_id == "map" and out.resolution == 1.0
    np.testing.assert_allclose(out.origin, [8.0, 0.0], atol=1e-12)
    expected = np.zeros((3, 2), dtype=bool)
    expected[2, 1] = True
    np.testing.assert_array_equal(out.occupied, expected)
    np.testing.assert_allclose(out.cell_centres(), [[9.5, 2.5]], atol=1e-12)
    with pytest.raises(ValueError, match="odom"):
        transform_grid(grid, Transform2D("map", "base", 0.0, 0.0, 0.0))


def test_obstacle_nodes_through_a_transform_equal_those_of_the_moved_grid() -> None:
    rng = np.random.default_rng(3)
    occupied = rng.random((60, 80)) < 0.05
    grid = OccupancyMap(occupied, 0.1, np.array([-3.0, -2.0]), "odom")
    moved = transform_grid(grid, ODOM_IN_MAP)
    paths = rng.uniform(-6.0, 6.0, (40, 2))
    direct = ObstacleNodes(moved).select(paths)
    through = ObstacleNodes(grid, transform=ODOM_IN_MAP).select(paths)
    assert len(direct) > 0
    np.testing.assert_allclose(np.sort(through, axis=0), np.sort(direct, axis=0), atol=1e-9)


# --- the robot ----------------------------------------------------------------------------------------------------------------------

def test_one_array_with_a_marker_in_odom_keeps_the_map_tracks(tiny_checkpoint: Path) -> None:
    """The first marker in ``odom``, the rest in ``map``, no transform source: the 3 map tracks are
    predicted, the odom one is counted (``frame_not_global``) and the warning names both frames."""
    cb, log = callbacks(tiny_checkpoint)
    for k in range(4):
        t = NOW + k * PERIOD
        msg = track_markers_message(np.arange(4), walkers_in_map(t), "map", t)
        msg.markers[0].header = type(msg.markers[0].header)(frame_id="odom", stamp=msg.markers[0].header.stamp)
        cb.on_tracks(msg, t)
        result = cb.on_tick(t + DELAY)[0]
    assert sorted(result.ids.tolist()) == [1, 2, 3]
    assert cb.service.dropped["frame_not_global"] == 4
    (warning,) = log.warnings("frame_not_global")
    assert "'odom'" in warning and "'map'" in warning
    assert result.frame_id == "map"


def test_a_tracker_that_changes_frame_is_transformed_with_a_lookup(tiny_checkpoint: Path) -> None:
    """Halfway, the tracker switches from ``map`` to ``odom`` (same people): with the lookup the tracks go on and their
    predictions equal those of a tracker that stayed in ``map``."""
    outs = []
    for switch in (False, True):
        cb, log = callbacks(tiny_checkpoint)
        cb.service.set_frame_lookup(static_lookup)
        for k in range(8):
            t = NOW + k * PERIOD
            pos = walkers_in_map(t)
            frame = "map"
            if switch and k >= 4:
                pos, frame = ODOM_IN_MAP.inverse().apply(pos), "odom"
            cb.on_tracks(track_markers_message(np.arange(4), pos, frame, t), t)
            result = cb.on_tick(t + DELAY)[0]
            if k >= 2:
                assert len(result.ids) == 4
        outs.append(result)
        assert not log.warnings() and dict(cb.service.dropped) == {}
    np.testing.assert_allclose(outs[1].history, outs[0].history, atol=1e-9)
    np.testing.assert_allclose(outs[1].paths, outs[0].paths, atol=1e-6)


def test_a_tracker_in_another_frame_without_lookup_is_counted_and_warned_each_period(tiny_checkpoint: Path) -> None:
    """No transform source: 25 s of an odom tracker at 10 Hz: every detection counted, one warning per throttle
    period (3 in 25 s), Health names the problem; the outputs stay in ``global_frame`` (empty, not ``""``)."""
    cb, log = callbacks(tiny_checkpoint)
    n_msgs = 250
    for k in range(n_msgs):
        t = NOW + k * 100_000_000
        cb.on_tracks(track_markers_message(np.arange(4), walkers_in_map(t), "odom", t), t)
        if k % 4 == 0:
            result = cb.on_tick(t + DELAY)[0]
            assert result.frame_id == "map" and len(result.ids) == 0
            if k % 40 == 0:
                health = cb.service.health()
                if k:
                    assert any("frame other than global_frame" in p for p in health.problems)
    assert cb.service.dropped["frame_not_global"] == 4 * n_msgs
    assert len(log.warnings("frame_not_global")) == math.ceil(25.0 / WARN_THROTTLE_S)


def test_a_lookup_that_has_no_transform_at_the_stamp_counts_no_transform(tiny_checkpoint: Path) -> None:
    cb, log = callbacks(tiny_checkpoint)
    cb.service.set_frame_lookup(lambda target, source, stamp: ODOM_IN_MAP if stamp >= NOW + 2 * PERIOD else None)
    for k in range(5):
        t = NOW + k * PERIOD
        cb.on_tracks(track_markers_message(np.arange(4), ODOM_IN_MAP.inverse().apply(walkers_in_map(t)), "odom", t), t)
    assert cb.service.dropped["no_transform"] == 8
    assert any("'odom'" in w and "'map'" in w for w in log.warnings("no_transform"))
    result = cb.on_tick(NOW + 4 * PERIOD + DELAY)[0]
    assert len(result.ids) == 4  # observed at 3 steps once the transform was known
    np.testing.assert_allclose(result.history[-1], walkers_in_map(NOW + 4 * PERIOD)[np.argsort(result.scene_ids)], atol=1e-9)


def test_a_map_in_another_frame_is_used_through_the_lookup_or_counted(tiny_checkpoint: Path) -> None:
    occupied = np.zeros((80, 120), dtype=bool)
    occupied[:, ::4] = True
    grid_odom = OccupancyMap(occupied, 0.1, np.array([-8.0, -4.0]), "odom")
    grid_map = transform_grid(grid_odom, ODOM_IN_MAP)  # 90 degrees: exact
    results = {}
    for case in ("map", "odom + lookup", "odom alone"):
        cb, log = callbacks(tiny_checkpoint)
        if case == "odom + lookup":
            cb.service.set_frame_lookup(static_lookup)
        cb.service.ingest_map(grid_map if case == "map" else grid_odom)
        for k in range(3):
            t = NOW + k * PERIOD
            cb.on_tracks(track_markers_message(np.arange(4), walkers_in_map(t), "map", t), t)
            results[case] = cb.on_tick(t + DELAY)[0]
        if case == "odom alone":
            assert results[case].first_pass_only and cb.service.dropped["map_frame_not_global"] >= 1
            assert any("'odom'" in w and "'map'" in w for w in log.warnings("map_frame_not_global"))
            assert "not used" in cb.service.health().map_state
        else:
            assert not results[case].first_pass_only and len(results[case].obstacles) > 0
    np.testing.assert_allclose(np.sort(results["odom + lookup"].obstacles, axis=0), np.sort(results["map"].obstacles, axis=0),
                               atol=1e-9)
    np.testing.assert_allclose(results["odom + lookup"].paths, results["map"].paths, atol=1e-6)


@pytest.mark.parametrize("global_frame", ["map", "odom"])
def test_outputs_are_always_in_the_global_frame(tiny_checkpoint: Path, global_frame: str) -> None:
    cb, _ = callbacks(tiny_checkpoint, global_frame=global_frame)
    result, paths_msg, points_msg = cb.on_tick(NOW)
    assert result.frame_id == global_frame and points_msg.header.frame_id == global_frame and points_msg.width == 0
    for k in range(3):
        t = NOW + k * PERIOD
        cb.on_tracks(track_markers_message(np.arange(2), walkers_in_map(t, 2), global_frame, t), t)
        result, paths_msg, points_msg = cb.on_tick(t + DELAY)
    assert len(result.ids) == 2 and result.frame_id == global_frame
    assert {m.header.frame_id for m in paths_msg.markers} == {global_frame}
    assert points_msg.header.frame_id == global_frame


def test_grid_turned_45_degrees_keeps_its_area_and_place() -> None:
    """Any other yaw: nearest-cell resampling; a 2 m x 1 m block keeps its area (within 10 %) and its centre."""
    occupied = np.zeros((40, 60), dtype=bool)
    occupied[10:20, 20:40] = True  # 20 x 10 cells of 0.1 m
    grid = OccupancyMap(occupied, 0.1, np.array([0.0, 0.0]), "odom")
    tf = Transform2D("map", "odom", 1.0, 2.0, math.pi / 4)
    out = transform_grid(grid, tf)
    assert abs(out.occupied.sum() - 200) <= 20
    np.testing.assert_allclose(out.cell_centres().mean(axis=0), tf.apply(grid.cell_centres().mean(axis=0)), atol=0.05)


def test_fallback_from_an_earlier_t0_is_continued_by_hand() -> None:
    from stgnit_ros.core.fallback import fallback_paths

    history = np.full((8, 2, 2), np.nan)
    history[6:, 0] = [[0.0, 0.0], [1.0, 0.5]]  # cv: (1, 0.5) per step, last seen at t0
    history[3, 1] = [5.0, 5.0]  # stationary
    paths, kind = fallback_paths(history, shift=np.array([2, 0]))
    assert kind.tolist() == ["cv", "stationary"]
    np.testing.assert_allclose(paths[0, 0], [1.0 + 3 * 1.0, 0.5 + 3 * 0.5])  # 2 steps to the tick's t0, then 1 ahead
    np.testing.assert_allclose(paths[:, 1], np.full((12, 2), 5.0))
