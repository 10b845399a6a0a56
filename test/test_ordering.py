import numpy as np
import pytest

from stgnit_ros.config import ModelConfig, OrderingConfig, StgnitConfig
from stgnit_ros.core.model import STGNIT
from stgnit_ros.core.ordering import cluster_labels, dbscan_order, inverse_permutation
from stgnit_ros.core.predictor import TwoPassPredictor
from test.conftest import walking_scene


def test_clusters_are_contiguous_and_order_is_canonical():
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [0.5, 0.0], [10.4, 0.2], [5.0, 5.0]])
    vel = np.zeros_like(pos)
    order = dbscan_order(pos, vel, OrderingConfig(ad=1.0, fd=1.0))
    assert order.tolist() == [0, 2, 4, 1, 3]  # clusters {0,2}, {4}, {1,3} by centroid x
    perm = np.random.default_rng(1).permutation(5)
    again = dbscan_order(pos[perm], vel[perm], OrderingConfig())
    assert perm[again].tolist() == order.tolist()
    inv = inverse_permutation(order)
    assert order[inv].tolist() == list(range(5))


def test_velocity_weight_separates_opposite_walkers():
    pos = np.array([[0.0, 0.0], [0.6, 0.0]])
    vel = np.array([[0.6, 0.0], [-0.6, 0.0]])
    apart = cluster_labels(pos, vel, OrderingConfig(ad=1.0, fd=1.0))
    together = cluster_labels(pos, vel, OrderingConfig(ad=1.0, fd=0.0))
    assert apart[0] != apart[1] and together[0] == together[1]


def test_shuffling_tracks_shuffles_outputs_the_same_way():
    model = STGNIT(ModelConfig())
    pred = TwoPassPredictor(model, StgnitConfig())
    hist, _ = walking_scene(9, seed=3, gap_prob=0.2)
    base = pred.predict(hist)
    perm = np.random.default_rng(0).permutation(9)
    shuffled = pred.predict(hist[:, perm])
    assert np.array_equal(shuffled.predicted, base.predicted[perm])
    np.testing.assert_allclose(shuffled.paths, base.paths[:, :, perm], atol=1e-5, equal_nan=True)


def test_non_finite_input_is_refused():
    pos = np.array([[0.0, 0.0], [np.nan, 1.0]])
    with pytest.raises(ValueError, match="finite"):
        dbscan_order(pos, np.zeros_like(pos))
