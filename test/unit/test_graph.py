import numpy as np
import torch

from stgnit_ros.core.graph import ObservationCodes, build_scene, collate, edge_features


def test_node_codes_table():
    obs = np.array([[1, 0, 1], [1, 1, 0], [0, 1, 0]], dtype=bool)  # [T=3, N=3]
    codes = ObservationCodes.nodes(obs)
    # t=0: observed nodes have no "before" -> now only.
    assert codes[0, 0].tolist() == [1, 1, 0, 0]
    assert codes[0, 1].tolist() == [0, 0, 0, 0]
    # t=1: node 0 now and before; node 1 now only; node 2 not now.
    assert codes[1, 0].tolist() == [1, 1, 1, 1]
    assert codes[1, 1].tolist() == [1, 1, 0, 0]
    assert codes[1, 2].tolist() == [0, 0, 0, 0]
    # t=2: node 0 not now (even though observed before).
    assert codes[2, 0].tolist() == [0, 0, 0, 0]
    assert codes[2, 1].tolist() == [1, 1, 1, 1]


def test_edge_codes_and_features():
    full, now, no = (torch.tensor(c) for c in (ObservationCodes.NOW_AND_BEFORE, ObservationCodes.NOW_ONLY, ObservationCodes.NOT_NOW))
    assert ObservationCodes.edges(full, full).tolist() == [1, 1, 1, 1]
    assert ObservationCodes.edges(full, now).tolist() == [1, 1, 0, 0]
    assert ObservationCodes.edges(now, now).tolist() == [1, 1, 0, 0]
    assert ObservationCodes.edges(full, no).tolist() == [0, 0, 0, 0]
    vi, vj = torch.tensor([3.0, 4.0, 1.0, 2.0]), torch.tensor([1.0, 1.0, 0.5, 0.5])
    assert edge_features(vi, vj, ObservationCodes.edges(full, full)).tolist() == [2.0, 3.0, 0.5, 1.5]
    assert edge_features(vi, vj, ObservationCodes.edges(full, now)).tolist() == [2.0, 3.0, 0.0, 0.0]


def test_build_scene_with_obstacles_and_collate():
    hist = np.full((8, 2, 2), np.nan)
    hist[:, 0] = np.stack([np.arange(8.0), np.zeros(8)], axis=1)
    hist[5:, 1] = [[0, 2], [0, 2], [0, 2]]
    scene = build_scene(hist, np.array([True, True]), obstacles=np.array([[1.0, 1.0]]))
    assert scene.num_nodes == 3 and scene.is_obstacle.tolist() == [False, False, True]
    # Origin = mean of t0 positions of observed nodes: ((7,0)+(0,2))/2.
    assert np.allclose(scene.origin, [3.5, 1.0])
    # Obstacle node: observed everywhere, velocity 0, code now-and-before after step 0.
    assert np.allclose(scene.features[:, 2, 2:], 0) and scene.codes[3, 2].tolist() == [1, 1, 1, 1]
    # Unobserved steps: position and velocity 0, and the step after a gap has velocity 0.
    assert np.allclose(scene.features[:5, 1], 0) and np.allclose(scene.features[5, 1, 2:], 0)
    other = build_scene(hist[:, :1], np.array([True]))
    batch = collate([scene, other])
    assert batch.features.shape == (2, 8, 3, 4)
    assert batch.node_mask.tolist() == [[True, True, True], [True, False, False]]
