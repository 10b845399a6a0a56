"""Splitting the tracks of one tick into spatial groups, each predicted as its own scene.

One scene per tick makes every track a neighbour of every other: a glitch
marker millions of metres away (or a second robot's far-off crowd) becomes a
node of everyone's graph and moves the scene origin, DBSCAN order and edge
features of all the others. Tracks whose latest positions are connected by
links no longer than ``radius`` form one group (single linkage, so a long
queue of people stays together); groups are predicted as separate scenes, so a
group's predictions are exactly those it would get alone.
"""

from __future__ import annotations

import numpy as np

from stgnit_ros.core.neighbours import pairs_within
from stgnit_ros.core.ordering import connected_labels


def spatial_groups(points: np.ndarray, radius: float) -> np.ndarray:
    """``[N]`` int64 group label (0..G-1, the largest group first) of ``points [N, 2]`` (finite).

    Two points are in one group when a chain of points, each within ``radius`` of the
    next, joins them. ``radius <= 0``: one group.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    n = len(points)
    if n == 0 or radius <= 0 or np.linalg.norm(points.max(axis=0) - points.min(axis=0)) <= radius:
        return np.zeros(n, dtype=np.int64)  # no pair is farther apart than the bounding box's diagonal
    labels = connected_labels(n, pairs_within(points, radius))  # numbered by lowest member, as scipy's components
    counts = np.bincount(labels)
    rank = np.empty_like(counts)
    rank[np.lexsort((np.arange(len(counts)), -counts))] = np.arange(len(counts))  # largest first, ties by first member
    return rank[labels].astype(np.int64)
