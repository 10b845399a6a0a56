"""Paths stop before the first occupied cell (core/stopping.py, ObstacleConfig.stop_at_obstacles)."""

from __future__ import annotations

import numpy as np

from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.predictor import TwoPassPredictor, stopped
from stgnit_ros.core.stopping import stop_at_obstacles
from stgnit_ros.core.transforms import Transform2D
from stgnit_ros.learn.scenarios import wall_scene
from stgnit_ros.weights import default_model_path


def _wall(x0: float = 3.0, thickness: float = 0.1, resolution: float = 0.05) -> OccupancyMap:
    """A wall x in [x0, x0 + thickness), y in [-5, 5) on a 20 m grid with origin (-10, -10)."""
    n = int(20 / resolution)
    c = -10 + (np.arange(n) + 0.5) * resolution
    x, y = np.meshgrid(c, c)
    return OccupancyMap((x >= x0) & (x < x0 + thickness) & (np.abs(y) < 5), resolution, np.array([-10.0, -10.0]), "map")


def _straight(speed_step: float, n_steps: int = 12, y: float = 0.0) -> np.ndarray:
    """``[1, T, 1, 2]`` a path from (0, y) along +x, ``speed_step`` metres per step."""
    steps = np.arange(1, n_steps + 1) * speed_step
    return np.stack([steps, np.full(n_steps, y)], axis=-1)[None, :, None, :]


def test_a_path_through_the_wall_stops_at_its_last_free_point():
    paths = _straight(0.5)  # x = 0.5, 1.0, ..., 6.0: the step to 3.0 enters the wall at x = 3.0
    out, stopped = stop_at_obstacles(paths, np.array([[0.0, 0.0]]), _wall())
    assert stopped == 1
    np.testing.assert_allclose(out[0, :5, 0], paths[0, :5, 0])  # up to x = 2.5 unchanged
    np.testing.assert_allclose(out[0, 5:, 0], np.tile([2.5, 0.0], (7, 1)))  # then held at x = 2.5


def test_a_thin_wall_between_two_steps_is_not_jumped():
    # 0.9 m steps: points at 2.7 and 3.6 lie on both sides of a 0.05 m wall at x = 3.0.
    paths = _straight(0.9)
    out, stopped = stop_at_obstacles(paths, np.array([[0.0, 0.0]]), _wall(thickness=0.05))
    assert stopped == 1 and np.allclose(out[0, 3:, 0], [2.7, 0.0])


def test_paths_clear_of_obstacles_and_nan_tracks_are_unchanged():
    free = _straight(0.5, y=7.0)  # passes beyond the wall's end (|y| < 5)
    nan = np.full_like(free, np.nan)
    paths = np.concatenate([free, nan], axis=2)
    start = np.array([[0.0, 7.0], [np.nan, np.nan]])
    out, stopped = stop_at_obstacles(paths, start, _wall())
    assert stopped == 0
    np.testing.assert_array_equal(out[:, :, 0], free[:, :, 0])
    assert np.isnan(out[:, :, 1]).all()


def test_first_step_blocked_holds_the_start():
    paths = _straight(0.5) + np.array([2.8, 0.0])  # starts at 2.8, the first step (3.3) crosses the wall
    out, stopped = stop_at_obstacles(paths, np.array([[2.8, 0.0]]), _wall())
    assert stopped == 1 and np.allclose(out[0, :, 0], [2.8, 0.0])


def test_grid_in_another_frame_is_used_through_the_transform():
    # Paths in `odom`; the grid is in `map`, and odom = map shifted by +1 m in x: the wall at map x = 3
    # is at odom x = 2 (Transform2D maps grid-frame points into the paths' frame).
    tf = Transform2D.from_translation_quaternion("odom", "map", -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    out, stopped = stop_at_obstacles(_straight(0.5), np.array([[0.0, 0.0]]), _wall(), tf)
    assert stopped == 1 and np.allclose(out[0, 3:, 0], [1.5, 0.0])


def test_the_predictor_stops_the_second_pass_and_keeps_the_first():
    scene = wall_scene(2)
    predictor = TwoPassPredictor.load(default_model_path())
    nodes = ObstacleNodes(scene.grid, predictor.config.obstacles)
    pr = predictor.predict(scene.history, nodes)
    assert not scene.grid.contains_occupied(pr.paths).any()
    assert not scene.blocked(pr.paths).any()
    assert scene.blocked(pr.first_pass).any()  # the first pass walks into the wall: the scene is a real test
    off = predictor.without_stop_layer()
    assert predictor.stops_at_obstacles() and not off.stops_at_obstacles() and not off.config.obstacles.stop_at_obstacles
    raw = off.predict(scene.history, ObstacleNodes(scene.grid, off.config.obstacles))
    moved = ~np.isclose(raw.paths, pr.paths).all(axis=(1, 3))  # [K, N] paths the layer changed
    assert moved.any()
    np.testing.assert_allclose(pr.probabilities, raw.probabilities)
    # stopped() on the unstopped prediction is exactly what the predictor publishes (the tools
    # score both from one prediction this way).
    again = stopped(raw, scene.history, nodes)
    np.testing.assert_array_equal(again.paths, pr.paths)
    np.testing.assert_array_equal(again.probabilities, pr.probabilities)
    assert stopped(raw, scene.history, None) is raw


def _sample_every_segment(paths: np.ndarray, start: np.ndarray, grid: OccupancyMap) -> np.ndarray:
    """Reference: ``[K, T, N]`` which segments hold an occupied sample, every segment sampled as the stop layer samples."""
    from stgnit_ros.core.stopping import MAX_SAMPLES, SAMPLES_PER_CELL

    k, _, n, _ = paths.shape
    prev = np.concatenate([np.broadcast_to(start[None, None], (k, 1, n, 2)), paths[:, :-1]], axis=1)
    seg = np.linalg.norm(paths - prev, axis=-1)
    samples = int(np.clip(np.ceil(np.nanmax(seg) * SAMPLES_PER_CELL / grid.resolution), 1, MAX_SAMPLES))
    frac = (np.arange(samples) + 1.0) / samples
    along = prev[..., None, :] + (paths - prev)[..., None, :] * frac[:, None]
    return grid.contains_occupied(along).any(axis=-1) & np.isfinite(seg)


def test_skipping_segments_clear_of_obstacles_changes_nothing():
    """Only segments whose bounding box holds an occupied cell are sampled: on random maps (fine and,
    above 4M cells, pooled blocks) with paths inside, across the edge of and outside the grid, and NaN
    tracks, the stopped paths equal those of a stop layer that samples every segment."""
    rng = np.random.default_rng(3)
    for shape, res in [((200, 300), 0.1), ((64, 64), 0.25), ((2100, 2050), 0.05)]:
        occ = rng.random(shape) < 0.002
        occ[shape[0] // 2, : shape[1] // 2] = True  # a wall
        grid = OccupancyMap(occ, res, np.array([-3.0, -2.0]))
        span = np.array([shape[1], shape[0]]) * res
        k, n = 3, 40
        start = np.array([-3.0, -2.0]) + rng.uniform(-0.1, 1.1, (n, 2)) * span
        steps = rng.normal(0, 0.5, (k, 12, n, 2)) + rng.normal(0, 0.8, (1, 1, n, 2))
        paths = start[None, None] + np.cumsum(steps, axis=1)
        paths[:, :, 0] = np.nan
        start[0] = np.nan
        out, stopped_count = stop_at_obstacles(paths, start, grid)
        blocked = _sample_every_segment(paths, start, grid)
        hit = np.cumsum(blocked, axis=1) > 0
        assert stopped_count == int(hit.any(axis=1).sum()) > 0
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), 12)  # [K, N]
        expected = paths.copy()
        for m, i in zip(*np.nonzero(first < 12)):
            expected[m, first[m, i] :, i] = paths[m, first[m, i] - 1, i] if first[m, i] > 0 else start[i]
        np.testing.assert_array_equal(out, expected)


def test_occupied_box_lookup_matches_the_cells():
    """``any_occupied_between`` against a brute-force scan of the cells (exact with single-cell blocks)."""
    rng = np.random.default_rng(5)
    grid = OccupancyMap(rng.random((50, 70)) < 0.01, 0.2, np.array([1.0, -4.0]))
    lo = np.array([1.0, -4.0]) + rng.uniform(-2, 15, (500, 2))
    hi = lo + rng.uniform(0, 3, (500, 2))
    got = grid.any_occupied_between(lo, hi)
    rows, cols = np.nonzero(grid.occupied)
    for (x0, y0), (x1, y1), g in zip(lo, hi, got):
        c0, c1 = np.floor((np.array([x0, x1]) - 1.0) / 0.2)
        r0, r1 = np.floor((np.array([y0, y1]) + 4.0) / 0.2)
        assert g == bool(((cols >= c0) & (cols <= c1) & (rows >= r0) & (rows <= r1)).any())
    assert grid.any_occupied_between(np.array([[np.nan, 0.0]]), np.array([[1.0, 1.0]]))[0]  # non-finite: sampled
