"""Whatever a tracker or a bag sends: nothing raises out of a callback, every rejection is counted,
predictions are finite (property-based, hypothesis).

The messages are real rclpy messages handed to the node's own callbacks
(``PredictorCallbacks``, as the node and the bag replay use them). The model is
a small random-init STGN-IT (robustness does not depend on its size or weights;
one test uses the default size).
"""

from __future__ import annotations

import array
import math
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from nav_msgs.msg import OccupancyGrid
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.core.service import MAX_COORDINATE_M, PredictionService, ServiceConfig
from stgnit_ros.ros.callbacks import PredictorCallbacks
from stgnit_ros.ros.messages import occupancy_grid_message, track_markers_message
from stgnit_ros.ros.point_cloud import cloud_points
from test.conftest import walking_scene

NOW = 1_000_000_000_000  # ns, sim time
PERIOD = 400_000_000
#: Counters that are about a whole message or a held track, not about one marker.
NOT_PER_MARKER = {"empty_array", "evicted_max_tracks"}
#: Skipped reasons of ADD markers that are not used (the rest of ``skipped`` is about other things).
ADD_SKIPPED = ("not_body_marker", "duplicate_marker", "cleared_by_deleteall", "namespace_not_selected")

PROFILE = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


#: The cloud carries every mode over the whole horizon here, so that ``check_tick`` can count every path's points in it.
WHOLE_CLOUD = {"cloud_modes": "all", "cloud_horizon_s": 4.8}


def callbacks_for(checkpoint: Path, **overrides) -> PredictorCallbacks:
    config = ServiceConfig(model_path=str(checkpoint), **(WHOLE_CLOUD | overrides))
    return PredictorCallbacks(PredictionService.from_config(config, log=lambda level, text: None))


def check_tick(cb: PredictorCallbacks, tick_ns: int) -> None:
    """A tick works, its paths are finite and both messages are built; no internal error so far."""
    service = cb.service
    out = cb.on_tick(tick_ns)
    assert out is not None, dict(service.dropped)
    result, paths_msg, points_msg = out
    assert np.isfinite(result.paths).all()
    assert result.paths.shape[2] == len(result.ids) == len(set(zip(result.namespaces.tolist(), result.ids.tolist())))
    assert np.isfinite(result.fallback_paths).all() and result.fallback_paths.shape[1] == len(result.fallback_ids)
    assert len(service.buffers) <= service.config.max_tracks
    source = cloud_points(points_msg)["source"]
    assert (source == 0).sum() == result.paths.shape[0] * result.paths.shape[1] * len(result.ids)
    assert (source > 0).sum() >= result.fallback_paths.shape[0] * len(result.fallback_ids)  # stationary ones: a ring each
    assert "internal_error" not in service.dropped


# --- tracks ------------------------------------------------------------------------------------------------------------------------

coordinate = st.one_of(
    st.floats(-30.0, 30.0),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e12, -1e12, 0.0, MAX_COORDINATE_M, 1.5 * MAX_COORDINATE_M, 1e-300]),
)
marker_id = st.one_of(st.integers(0, 12), st.sampled_from([-1, -(2**31), 2**31 - 1, 99_999]))
stamp_offset_s = st.one_of(st.floats(-4.0, 0.3), st.sampled_from([0.0, -100.0, 5.0, 1e5]))


@st.composite
def markers(draw: st.DrawFn, now_ns: int) -> Marker:
    m = Marker()
    m.ns = draw(st.sampled_from(["people", "people", "heads", "", "größe"]))
    m.id = draw(marker_id)
    m.action = draw(st.sampled_from([Marker.ADD, Marker.ADD, Marker.ADD, Marker.MODIFY, Marker.DELETE, Marker.DELETEALL, 1, 7, 255]))
    m.type = draw(st.sampled_from([Marker.CYLINDER, Marker.CYLINDER, Marker.SPHERE, Marker.CUBE, Marker.MESH_RESOURCE,
                                   Marker.TEXT_VIEW_FACING, Marker.ARROW, Marker.LINE_STRIP]))
    m.header.frame_id = draw(st.sampled_from(["map", "map", "map", "odom", ""]))
    if draw(st.integers(0, 9)) == 0:
        m.header.stamp = Time()  # unstamped
    else:
        t = now_ns + round(draw(stamp_offset_s) * 1e9)
        m.header.stamp = Time(sec=max(-(2**31), min(2**31 - 1, t // 1_000_000_000)), nanosec=t % 1_000_000_000)
    m.pose.position.x = draw(coordinate)
    m.pose.position.y = draw(coordinate)
    return m


@st.composite
def marker_arrays(draw: st.DrawFn, now_ns: int) -> MarkerArray:
    return MarkerArray(markers=draw(st.lists(markers(now_ns), max_size=40)))


def account(cb: PredictorCallbacks, msg: MarkerArray, receive_ns: int) -> None:
    """Feed ``msg``; every ADD (or unknown-action) marker is stored or counted exactly once."""
    service = cb.service
    before_stored = service.observations_stored
    before_dropped = {k: v for k, v in service.dropped.items() if k not in NOT_PER_MARKER}
    before_skipped = {k: service.skipped.get(k, 0) for k in ADD_SKIPPED}
    cb.on_tracks(msg, receive_ns)
    assert "internal_error" not in service.dropped
    considered = sum(1 for m in msg.markers if m.action not in (Marker.DELETE, Marker.DELETEALL))
    dropped = sum(v for k, v in service.dropped.items() if k not in NOT_PER_MARKER) - sum(before_dropped.values())
    skipped = sum(service.skipped.get(k, 0) for k in ADD_SKIPPED) - sum(before_skipped.values())
    # Unselected namespaces also count their DELETE / DELETEALL markers as namespace_not_selected.
    unselected_deletes = 0
    wanted = service.config.track_namespaces
    if "*" not in wanted:
        unselected_deletes = sum(1 for m in msg.markers if m.ns not in wanted and m.action in (Marker.DELETE, Marker.DELETEALL))
    assert considered == service.observations_stored - before_stored + dropped + skipped - unselected_deletes
    if not msg.markers:
        assert service.dropped["empty_array"] >= 1


@PROFILE
@given(st.lists(marker_arrays(NOW), min_size=1, max_size=4), st.sampled_from([["*"], ["people"]]), st.sampled_from([500, 5]))
def test_arbitrary_marker_arrays_are_counted_and_predictions_finite(tiny_checkpoint: Path, messages: list[MarkerArray],
                                                                   namespaces: list[str], max_tracks: int) -> None:
    cb = callbacks_for(tiny_checkpoint, track_namespaces=namespaces, max_tracks=max_tracks)
    t = NOW
    # A few regular walkers first, so that ticks have something to predict.
    walkers, _ = walking_scene(3, seed=0, t_obs=10)
    for k in range(10):
        t = NOW - PERIOD * (10 - k)
        cb.on_tracks(track_markers_message(np.arange(3), walkers[k], "map", t), t)
    for i, msg in enumerate(messages):
        receive = NOW + i * PERIOD // 4
        account(cb, msg, receive)
        check_tick(cb, receive + 1)


def test_5000_markers_in_one_message(tiny_checkpoint: Path) -> None:
    rng = np.random.default_rng(0)
    ids, pos = rng.integers(0, 3000, 5000), rng.uniform(-40, 40, (5000, 2))  # duplicate ids too
    pos[::7] = math.nan
    cb = callbacks_for(tiny_checkpoint, edge_radius=2.0)
    for k in range(4):  # the same crowd at four steps: histories that meet the condition
        t = NOW + k * PERIOD
        account(cb, track_markers_message(ids, pos, "map", t), t)
    assert cb.service.dropped["refused_new_track"] > 0 and cb.service.dropped["non_finite_position"] > 0
    assert len(cb.service.buffers) == cb.service.config.max_tracks
    check_tick(cb, NOW + 3 * PERIOD + 100_000_000)
    assert len(cb.service.last_result.ids) > 0


def test_a_wild_coordinate_does_not_spoil_the_others(small_checkpoint: Path) -> None:
    """A 1e12 m detection is rejected; the scene's other tracks are predicted as without it."""
    hist, _ = walking_scene(5, seed=4)
    outs = []
    for wild in (False, True):
        cb = callbacks_for(small_checkpoint)
        for k in range(8):
            t = NOW + k * PERIOD
            pos = hist[k].copy()
            ids = np.arange(5)
            if wild:
                ids, pos = np.append(ids, 9), np.vstack([pos, [1e12, 0.0]])
            cb.on_tracks(track_markers_message(ids, pos, "map", t), t)
        outs.append(cb.on_tick(NOW + 7 * PERIOD + 100_000_000)[0])
        if wild:
            assert cb.service.dropped["position_out_of_range"] == 8
    np.testing.assert_array_equal(outs[0].ids, outs[1].ids)
    np.testing.assert_allclose(outs[0].paths, outs[1].paths)


# --- maps --------------------------------------------------------------------------------------------------------------------------

resolution = st.one_of(st.floats(0.01, 2.0), st.sampled_from([0.0, -0.1, -1.0, math.nan, math.inf, 1e-12, 1e6, 3e38]))


@st.composite
def grids(draw: st.DrawFn) -> OccupancyGrid:
    msg = OccupancyGrid()
    w, h = draw(st.integers(0, 48)), draw(st.integers(0, 48))
    msg.info.width, msg.info.height = w, h
    msg.info.resolution = draw(resolution)
    n = w * h if draw(st.integers(0, 4)) else draw(st.integers(0, 3000))
    values = draw(st.sampled_from(["random", "unknown", "occupied", "free"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    data = {"random": rng.integers(-128, 128, n), "unknown": np.full(n, -1), "occupied": np.full(n, 100), "free": np.zeros(n)}[values]
    msg.data = array.array("b", data.astype(np.int8).tobytes())
    msg.info.origin.position.x = draw(st.one_of(st.floats(-20, 20), st.sampled_from([math.nan, math.inf, 1e12])))
    msg.info.origin.position.y = draw(st.floats(-20, 20))
    q = draw(st.sampled_from([(0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, -1.0), (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.38268343, 0.92387953)]))
    msg.info.origin.orientation.x, msg.info.origin.orientation.y, msg.info.origin.orientation.z, msg.info.origin.orientation.w = q
    msg.header.frame_id = draw(st.sampled_from(["map", "map", "odom", ""]))
    return msg


def feed_walkers(cb: PredictorCallbacks, until_ns: int, n: int = 6) -> None:
    hist, _ = walking_scene(n, seed=1)
    for k in range(8):
        t = until_ns - (7 - k) * PERIOD
        cb.on_tracks(track_markers_message(np.arange(n), hist[k], "map", t), t)


def check_map(cb: PredictorCallbacks, msg: OccupancyGrid) -> None:
    """The grid is taken (it becomes the map), skipped as unchanged or rejected with exactly one count."""
    service = cb.service
    before = sum(service.dropped.values())
    before_unchanged = service.skipped["map_unchanged"]
    old_map = service.map
    cb.on_map(msg, NOW)
    assert "internal_error" not in service.dropped
    rejected = sum(service.dropped.values()) - before
    taken = service.map is not old_map
    unchanged = service.skipped["map_unchanged"] - before_unchanged  # the same grid again: skipped, not converted
    assert rejected + taken + unchanged == 1
    if taken:
        assert service.map.occupied.shape == (msg.info.height, msg.info.width)


@PROFILE
@given(st.lists(grids(), min_size=1, max_size=3))
def test_arbitrary_grids_are_taken_or_counted(tiny_checkpoint: Path, messages: list[OccupancyGrid]) -> None:
    cb = callbacks_for(tiny_checkpoint)
    feed_walkers(cb, NOW)
    for msg in messages:
        check_map(cb, msg)
        check_tick(cb, NOW + 100_000_000)


@pytest.mark.parametrize("case", ["1x1", "all_unknown", "10000x10000"])
def test_extreme_grids(tiny_checkpoint: Path, case: str) -> None:
    cb = callbacks_for(tiny_checkpoint)
    feed_walkers(cb, NOW)
    if case == "1x1":
        grid = OccupancyMap(np.ones((1, 1), bool), 0.5, np.array([-1.0, -1.0]), "map")
    elif case == "all_unknown":
        grid = OccupancyMap(np.zeros((300, 200), bool), 0.05, np.array([-5.0, -5.0]), "map")
    else:
        occ = np.zeros((10000, 10000), bool)
        occ[::7, ::3] = True  # 4.8 million occupied cells
        grid = OccupancyMap(occ, 0.01, np.array([-50.0, -50.0]), "map")
    msg = occupancy_grid_message(grid, NOW)
    if case == "all_unknown":
        msg.data = array.array("b", np.full(300 * 200, -1, np.int8).tobytes())
    del grid
    check_map(cb, msg)
    check_tick(cb, NOW + 100_000_000)
    service = cb.service
    assert service.map is not None
    n_points = len(service.obstacle_nodes.points)
    if case == "10000x10000":
        assert 0 < n_points <= (100 / 0.4) ** 2  # pooled to 0.4 m squares
        assert len(service.last_result.obstacles) > 0
    else:
        assert n_points == {"1x1": 1, "all_unknown": 0}[case]


# --- the core ----------------------------------------------------------------------------------------------------------------------

finite_coord = st.one_of(st.floats(-50.0, 50.0, width=32), st.sampled_from([0.0, 1e6, -1e6, MAX_COORDINATE_M]))


@PROFILE
@given(
    hnp.arrays(np.float64, st.tuples(st.just(8), st.integers(1, 12), st.just(2)), elements=finite_coord),
    hnp.arrays(bool, st.tuples(st.just(8), st.integers(1, 12)), elements=st.booleans()),
    st.booleans(),
)
def test_core_predictions_are_finite(tiny_checkpoint: Path, positions: np.ndarray, hidden: np.ndarray, with_map: bool) -> None:
    predictor = TwoPassPredictor.load(tiny_checkpoint)
    n = min(positions.shape[1], hidden.shape[1])
    hist = positions[:, :n].copy()
    hist[hidden[:, :n]] = np.nan
    nodes = None
    if with_map:
        occ = np.zeros((50, 50), bool)
        occ[::4, ::5] = True
        nodes = ObstacleNodes(OccupancyMap(occ, 0.2, np.array([-5.0, -5.0])), predictor.config.obstacles)
    pred = predictor.predict(hist, nodes)
    assert pred.paths.shape == (3, 12, n, 2)
    assert np.isfinite(pred.paths[:, :, pred.predicted]).all()
    assert np.isnan(pred.paths[:, :, ~pred.predicted]).all()


def test_tracks_of_the_message_are_not_evicted_for_its_new_ones(tiny_checkpoint: Path) -> None:
    """Full buffers and a message with every held track plus a new one: the held keep their slots."""
    cb = callbacks_for(tiny_checkpoint, max_tracks=3)
    hist, _ = walking_scene(4, seed=2)
    for k in range(3):
        t = NOW + k * PERIOD
        cb.on_tracks(track_markers_message(np.arange(3), hist[k, :3], "map", t), t)
    t = NOW + 3 * PERIOD
    cb.on_tracks(track_markers_message(np.arange(4), hist[3], "map", t), t)
    service = cb.service
    assert service.dropped["refused_new_track"] == 1 and "evicted_max_tracks" not in service.dropped
    assert sorted(service.buffers.key(s)[1] for s in np.flatnonzero(service.buffers.in_use)) == [0, 1, 2]
    result = cb.on_tick(t + 100_000_000)[0]
    np.testing.assert_allclose(result.history[-4:, np.argsort(result.scene_ids)], hist[:4, :3])


# --- the tests' own robustness -------------------------------------------------------------------------------------

def test_concurrent_runs_get_distinct_ros_domain_ids(tmp_path: Path) -> None:
    """Runs on one host reserve their ROS domain id with a lock: while this process holds all ids but one, another
    process (a concurrent test run) gets exactly that one; every reservation here is distinct."""
    import subprocess
    import sys

    from test.conftest import DOMAIN_IDS, reserve_domain_id

    held = [reserve_domain_id(tmp_path) for _ in range(len(DOMAIN_IDS) - 1)]
    ids = [domain for domain, _ in held]
    assert len(set(ids)) == len(ids)
    (free,) = set(DOMAIN_IDS) - set(ids)
    code = f"from pathlib import Path; from test.conftest import reserve_domain_id; print(reserve_domain_id(Path({str(tmp_path)!r}))[0])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=Path(__file__).parents[2], timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert int(out.stdout.split()[-1]) == free
    held.append(reserve_domain_id(tmp_path))  # the subprocess ended: its id is free again
    assert held[-1][0] == free
    with pytest.raises(RuntimeError, match="held by another test run"):
        reserve_domain_id(tmp_path)
    for _, handle in held:
        handle.close()
    assert reserve_domain_id(tmp_path)[0] in DOMAIN_IDS  # released ids are free again


def test_hypothesis_profile_is_derandomised_in_ci() -> None:
    import os
    import subprocess
    import sys

    code = "import test.conftest; from hypothesis import settings; d = settings.default; print(d.derandomize, d.database)"
    env = {**os.environ, "CI": "true"}
    env.pop("HYPOTHESIS_PROFILE", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=Path(__file__).parents[2], env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-2:] == ["True", "None"]
