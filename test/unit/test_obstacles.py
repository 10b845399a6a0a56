import numpy as np

from stgnit_ros.config import ObstacleConfig
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap, pooled_obstacle_points


def _grid() -> OccupancyMap:
    occ = np.zeros((20, 30), dtype=bool)  # 2 m x 3 m at 0.1 m, origin (-1, 0)
    occ[5, 10] = True  # centre (-1 + 1.05, 0.55) = (0.05, 0.55)
    occ[15, 25] = True  # centre (1.55, 1.55)
    occ[0, 0] = True  # centre (-0.95, 0.05)
    return OccupancyMap(occ, 0.1, np.array([-1.0, 0.0]))


def test_cell_centres_and_contains():
    g = _grid()
    c = g.cell_centres()
    assert np.allclose(sorted(map(tuple, c)), sorted([(0.05, 0.55), (1.55, 1.55), (-0.95, 0.05)]))
    assert g.contains_occupied(np.array([[0.06, 0.52], [0.2, 0.52], [np.nan, 0.0], [100.0, 0.0]])).tolist() == [True, False, False, False]


def test_from_values_threshold_and_unknown():
    values = np.array([[-1, 64], [65, 100]])
    g = OccupancyMap.from_values(values, 1.0, np.zeros(2), occupied_threshold=65)
    assert g.occupied.tolist() == [[False, False], [True, True]]


def test_selection_within_distance_nearest_first_capped():
    g = _grid()
    path = np.array([[0.05, 0.0], [0.05, 0.1]])  # 0.45 m from the (0.05, 0.55) cell
    sel = ObstacleNodes(g, ObstacleConfig(obstacle_distance=0.8, cell_size=0.1)).select(path)
    assert np.allclose(sel, [[0.05, 0.55]])
    wide = ObstacleNodes(g, ObstacleConfig(obstacle_distance=5.0, cell_size=0.1, max_obstacle_nodes=2)).select(path)
    assert np.allclose(wide, [[0.05, 0.55], [-0.95, 0.05]])  # the two nearest of three
    none = ObstacleNodes(g, ObstacleConfig(obstacle_distance=0.3, cell_size=0.1)).select(path)
    assert none.shape == (0, 2)


def test_pooling_merges_cells():
    occ = np.zeros((4, 4), dtype=bool)
    occ[0:2, 0:2] = True
    g = OccupancyMap(occ, 0.1, np.zeros(2))
    pts = pooled_obstacle_points(g, 0.4)
    assert np.allclose(pts, [[0.1, 0.1]])


def brute_force_selection(points: np.ndarray, path: np.ndarray, config: ObstacleConfig) -> np.ndarray:
    """The obstacle nodes by their definition: every (obstacle point, path point) distance (as ``GridIndex``
    computes it), each point's nearest path point, those within ``obstacle_distance``, sorted by (distance, x, y),
    at most ``max_obstacle_nodes``."""
    path = path[np.isfinite(path).all(axis=1)]
    if len(points) == 0 or len(path) == 0 or config.max_obstacle_nodes <= 0:
        return np.zeros((0, 2))
    diff = path[None, :, :] - points[:, None, :]
    nearest = np.sqrt((diff * diff).sum(axis=-1)).min(axis=1)
    cand = np.flatnonzero(nearest <= config.obstacle_distance)
    order = np.lexsort((points[cand, 1], points[cand, 0], nearest[cand]))
    return points[cand[order[: config.max_obstacle_nodes]]]


def test_selection_equals_the_brute_force_definition_on_random_maps():
    """Catches, against every pair's distance on random maps and paths: a point within obstacle_distance left out
    (the cell raster, the path points left out of the search near its edge or beyond the map's cells, a pair just
    inside the distance), a point's distance that is not its nearest path point's, a wrong order or cap, a path point
    outside the map or NaN breaking the choice."""
    rng = np.random.default_rng(7)
    for case in range(120):
        occ = rng.random((60, 80)) < float(rng.choice([0.01, 0.05, 0.2]))
        grid = OccupancyMap(occ, 0.1, np.array([-3.0, -2.0]))
        config = ObstacleConfig(obstacle_distance=float(rng.choice([0.2, 0.5, 0.8, 1.5])), cell_size=float(rng.choice([0.1, 0.2, 0.4])),
                                max_obstacle_nodes=int(rng.choice([0, 5, 48, 1000])))
        nodes = ObstacleNodes(grid, config)
        path = rng.normal([1.0, 1.0], float(rng.choice([0.5, 2.0, 6.0])), (int(rng.integers(1, 400)), 2))
        if case % 5 == 0:
            path[rng.integers(0, len(path), 3)] = np.nan
        if case % 7 == 0:  # path points just inside and just outside obstacle_distance of a point (along x)
            pick = nodes.points[rng.integers(0, len(nodes.points), 4)] if len(nodes.points) else np.zeros((0, 2))
            path = np.concatenate([path, pick + [0.999 * config.obstacle_distance, 0.0], pick + [0.0, 1.001 * config.obstacle_distance]])
        np.testing.assert_array_equal(nodes.select(path), brute_force_selection(nodes.points, path, config), err_msg=f"case {case}")
