"""Paths stop before the first occupied cell (core/stopping.py, ObstacleConfig.stop_at_obstacles)."""

from __future__ import annotations

import numpy as np

from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.predictor import TwoPassPredictor, stopped
from stgnit_ros.core.stopping import stop_at_obstacles
from stgnit_ros.core.transforms import Transform2D
from stgnit_ros.tools.scenarios import wall_scene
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
