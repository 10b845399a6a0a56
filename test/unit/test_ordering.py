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


def test_labels_are_scikit_learns_dbscan_with_one_sample():
    """The connected-component labels equal scikit-learn's DBSCAN(min_samples=1), numbering included:
    random crowds of 1-150 nodes (positions and velocities, fd 0 and 1), a 300-node chain
    (the longest propagation), isolated nodes and an empty scene."""
    from sklearn.cluster import DBSCAN

    rng = np.random.default_rng(7)
    cases = []
    for _ in range(300):
        n = int(rng.integers(1, 150))
        cases.append((rng.uniform(0, rng.uniform(1, 25), (n, 2)), rng.normal(0, 0.6, (n, 2))))
    chain = np.stack([np.arange(300) * 0.9, np.zeros(300)], axis=1)[rng.permutation(300)]
    cases += [(chain, np.zeros_like(chain)), (np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]]), np.zeros((3, 2)))]
    for pos, vel in cases:
        for fd in (0.0, 1.0):
            config = OrderingConfig(ad=1.0, fd=fd)
            want = DBSCAN(eps=config.ad, min_samples=1).fit_predict(np.concatenate([pos, fd * vel], axis=1))
            np.testing.assert_array_equal(cluster_labels(pos, vel, config), want)
    assert cluster_labels(chain, np.zeros_like(chain), OrderingConfig(ad=1.0)).max() == 0  # one cluster
    assert cluster_labels(np.zeros((0, 2)), np.zeros((0, 2)), OrderingConfig()).shape == (0,)
