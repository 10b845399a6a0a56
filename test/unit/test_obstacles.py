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
