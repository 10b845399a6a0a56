"""DBSCAN node ordering: interacting nodes next to each other in the matrices.

The time-extrapolator CNN's kernel spans neighbouring rows of the node axis,
so the row order matters. Nodes (pedestrians and obstacle nodes) are clustered
with DBSCAN (scikit-learn) and laid out cluster by cluster.

The order is canonical: it depends on the set of nodes, not on the order they
were given in, so shuffling the input tracks shuffles the output the same way.
"""

from __future__ import annotations

import numpy as np
import sklearn
from sklearn.cluster import DBSCAN

from stgnit_ros.config import OrderingConfig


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
    """``[N]`` DBSCAN labels on ``[x, y, fd*dx, fd*dy]`` with ``eps = ad``, ``min_samples = 1``."""
    feats = np.concatenate([np.asarray(positions, dtype=np.float64), config.fd * np.asarray(velocities, dtype=np.float64)], axis=1)
    if not np.isfinite(feats).all():
        raise ValueError("DBSCAN ordering needs finite positions and velocities")
    # Checked here once: scikit-learn's own validation is half of a call's 1.2 ms (twice per tick).
    with sklearn.config_context(assume_finite=True, skip_parameter_validation=True):
        return DBSCAN(eps=config.ad, min_samples=1).fit_predict(feats)


def inverse_permutation(order: np.ndarray) -> np.ndarray:
    """``inv`` with ``inv[order[k]] = k``: row of each original node."""
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    return inv
