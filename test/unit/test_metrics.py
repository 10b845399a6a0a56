import numpy as np

from stgnit_ros.core.baselines import cvm, cvm_fan
from stgnit_ros.core.metrics import ErrorTally, min_ade_fde, share_in_obstacles
from stgnit_ros.core.obstacles import OccupancyMap


def test_min_ade_fde_hand_computed():
    truth = np.zeros((2, 1, 2))
    pred = np.zeros((2, 2, 1, 2))
    pred[0, :, 0] = [[3.0, 4.0], [3.0, 4.0]]  # ADE 5, FDE 5
    pred[1, :, 0] = [[0.0, 0.0], [0.0, 8.0]]  # ADE 4, FDE 8
    ade, fde = min_ade_fde(pred, truth)
    assert np.allclose(ade, [4.0]) and np.allclose(fde, [5.0])  # minimised separately
    a1, f1 = min_ade_fde(pred, truth, k=1)
    assert np.allclose(a1, [5.0]) and np.allclose(f1, [5.0])


def test_share_in_obstacles_and_tally():
    g = OccupancyMap(np.array([[True, False]]), 1.0, np.zeros(2))
    assert share_in_obstacles(g, np.array([[0.5, 0.5], [1.5, 0.5], [0.2, 0.2], [np.nan, 0]])) == 2 / 3
    t = ErrorTally()
    t.add(np.array([1.0, 3.0]), np.array([2.0, 4.0]), np.array([True, False]))
    assert t.ade == 2.0 and t.fde == 3.0 and t.n == 2 and t.n_incomplete == 1


def test_cvm_uses_last_two_observed_positions_across_gaps():
    h = np.full((8, 1, 2), np.nan)
    h[3, 0] = [0.0, 0.0]
    h[7, 0] = [4.0, 0.0]  # gap of 4 steps: 1 m/step
    p = cvm(h, t_pred=3)
    assert np.allclose(p[0, :, 0], [[5, 0], [6, 0], [7, 0]])
    fan = cvm_fan(h, np.pi / 2, t_pred=1)
    assert np.allclose(fan[:, 0, 0], [[5, 0], [4, 1], [4, -1]])
