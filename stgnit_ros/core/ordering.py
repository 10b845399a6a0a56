"""DBSCAN node ordering: interacting nodes next to each other in the matrices.

The time-extrapolator CNN's kernel spans neighbouring rows of the node axis,
so the row order matters. Nodes (pedestrians and obstacle nodes) are clustered
with DBSCAN and laid out cluster by cluster. With ``min_samples = 1`` (the
paper's setting: every node is a core point) DBSCAN's clusters are the connected
components of the graph of nodes within ``eps`` of each other, which is how they
are computed here (the pairs from a grid of cells, ``core/neighbours.py``, then label propagation:
the same labels as scikit-learn's ``DBSCAN``, without importing it or scipy).

The order is canonical: it depends on the set of nodes, not on the order they
were given in, so shuffling the input tracks shuffles the output the same way.
"""

from __future__ import annotations

import numpy as np

from stgnit_ros.config import OrderingConfig
from stgnit_ros.core.neighbours import pairs_within


def dbscan_order(
    positions: np.ndarray,
    velocities: np.ndarray,
    config: OrderingConfig | None = None,
) -> np.ndarray:
    """Permutation ``[N]`` (new row k = old node ``order[k]``).

    Args:
        positions: ``[N, 2]`` last observed position of each node (metres).
        velocities: ``[N, 2]`` last displacement per step (metres; 0 for obstacles).
        config: ``ad`` (DBSCAN eps, metres) and ``fd`` (weight of the velocity
            part of the clustering feature). Disabled = canonical sort by
            position only, with no clustering.
    """
    config = config or OrderingConfig()
    n = len(positions)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    positions = np.asarray(positions, dtype=np.float64)
    if not config.enabled:
        return np.lexsort((positions[:, 1], positions[:, 0]))
    labels = cluster_labels(positions, velocities, config)
    # Canonical cluster order: by cluster centroid x, then y.
    n_clusters = labels.max() + 1
    counts = np.bincount(labels, minlength=n_clusters).astype(float)
    cx = np.bincount(labels, weights=positions[:, 0], minlength=n_clusters) / counts
    cy = np.bincount(labels, weights=positions[:, 1], minlength=n_clusters) / counts
    cluster_rank = np.empty(n_clusters, dtype=np.int64)
    cluster_rank[np.lexsort((cy, cx))] = np.arange(n_clusters)
    return np.lexsort((positions[:, 1], positions[:, 0], cluster_rank[labels]))


def cluster_labels(positions: np.ndarray, velocities: np.ndarray, config: OrderingConfig) -> np.ndarray:
    """``[N]`` DBSCAN labels on ``[x, y, fd*dx, fd*dy]`` with ``eps = ad``, ``min_samples = 1``.

    Connected components of the pairs at distance ``<= ad``, numbered in order of their lowest
    node index, as scikit-learn's ``DBSCAN(eps=ad, min_samples=1).fit_predict`` numbers them.
    """
    feats = np.concatenate([np.asarray(positions, dtype=np.float64), config.fd * np.asarray(velocities, dtype=np.float64)], axis=1)
    if not np.isfinite(feats).all():
        raise ValueError("DBSCAN ordering needs finite positions and velocities")
    pairs = pairs_within(feats, config.ad)  # [E, 2], i < j, distance over all four features
    return connected_labels(len(feats), pairs)


def connected_labels(n: int, pairs: np.ndarray) -> np.ndarray:
    """``[n]`` connected-component labels of the undirected graph with edges ``pairs [E, 2]``,
    numbered in order of each component's lowest node index.

    Every node takes the lowest label among itself and its neighbours, then the label of that
    label (pointer jumping), until nothing changes: each label ends as its component's lowest index.
    """
    lab = np.arange(n)
    if len(pairs) == 0:
        return lab
    i, j = pairs[:, 0], pairs[:, 1]
    while True:
        new = lab.copy()
        np.minimum.at(new, i, lab[j])
        np.minimum.at(new, j, lab[i])
        new = new[new]
        if np.array_equal(new, lab):
            return np.unique(lab, return_inverse=True)[1].astype(np.int64)
        lab = new


def inverse_permutation(order: np.ndarray) -> np.ndarray:
    """``inv`` with ``inv[order[k]] = k``: row of each original node."""
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    return inv
