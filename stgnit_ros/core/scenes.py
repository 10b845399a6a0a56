"""Splitting the tracks of one tick into spatial groups, each predicted as its own scene.

One scene per tick makes every track a neighbour of every other: a glitch
marker millions of metres away (or a second robot's far-off crowd) becomes a
node of everyone's graph and moves the scene origin, DBSCAN order and edge
features of all the others. Tracks whose latest positions are connected by
links no longer than ``radius`` form one group (single linkage, so a long
queue of people stays together); groups are predicted as separate scenes, so a
group's predictions are exactly those it would get alone.

The groups come from a grid of cells of side just under ``radius / sqrt(2)``: the points of one
cell are all within ``radius`` of each other, so only pairs of neighbouring cells are tested, and a
cell pair is tested only until one of its point pairs is close enough. The cost is linear in the
number of points for a crowd of a given density (a list of every pair within ``radius``, at the
``scene_split_m`` of tens of metres, is quadratic in the size of a group).
"""

from __future__ import annotations

import numpy as np

from stgnit_ros.core.neighbours import cell_pairs, cell_runs, compress_cells, distances
from stgnit_ros.core.ordering import connected_labels

#: Cell pairs with at most this many point pairs are tested all at once (vectorised); larger ones one at a time,
#: skipped once their cells are joined.
_BATCH_PAIRS = 4096
#: The half of the 5 x 5 stencil of neighbouring cells (cells up to two apart can hold points within the radius).
_HALF_STENCIL = tuple((dx, dy) for dx in range(3) for dy in range(-2, 3) if dx > 0 or dy > 0)


def spatial_groups(points: np.ndarray, radius: float) -> np.ndarray:
    """``[N]`` int64 group label (0..G-1, the largest group first) of ``points [N, 2]`` (finite).

    Two points are in one group when a chain of points, each within ``radius`` of the
    next, joins them. ``radius <= 0``: one group.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    n = len(points)
    if n == 0 or radius <= 0 or np.linalg.norm(points.max(axis=0) - points.min(axis=0)) <= radius:
        return np.zeros(n, dtype=np.int64)  # no pair is farther apart than the bounding box's diagonal
    labels = _lowest_member_labels(_cell_components(points, float(radius)))
    counts = np.bincount(labels)
    rank = np.empty_like(counts)
    rank[np.lexsort((np.arange(len(counts)), -counts))] = np.arange(len(counts))  # largest first, ties by first member
    return rank[labels].astype(np.int64)


def _cell_components(points: np.ndarray, radius: float) -> np.ndarray:
    """``[N]`` a component id of each point (any numbering) of the graph of pairs within ``radius``."""
    n = len(points)
    side = radius / np.sqrt(2.0) * (1.0 - 1e-9)  # a cell's diagonal is below the radius: its points are all linked
    cells = np.stack([compress_cells(np.floor(points[:, k] / side), 3) for k in range(2)], axis=1)  # stencil reach 2
    order, start, count, key, span = cell_runs(cells, 2)
    pts = points[order]  # sorted by cell: cell u holds pts[start[u] : start[u] + count[u]]
    cand_a, cand_b = [], []
    for dx, dy in _HALF_STENCIL:
        target = key + dx * span[1] + dy
        pos = np.minimum(np.searchsorted(key, target), len(key) - 1)
        a = np.flatnonzero(key[pos] == target)
        cand_a.append(a)
        cand_b.append(pos[a])
    ca, cb = np.concatenate(cand_a), np.concatenate(cand_b)
    weight = count[ca] * count[cb]
    light = weight <= _BATCH_PAIRS
    la, lb = ca[light], cb[light]
    ia, ib = cell_pairs(start[la], count[la], start[lb], count[lb])
    near = distances(pts[ia], pts[ib]) <= radius
    point_cell = np.repeat(np.arange(len(start)), count)
    links = [np.stack([point_cell[ia[near]], point_cell[ib[near]]], axis=1)]
    comp = connected_labels(len(start), np.concatenate(links))
    heavy = np.flatnonzero(~light)
    if len(heavy):
        parent = list(range(int(comp.max()) + 1))

        def find(u: int) -> int:
            while parent[u] != u:
                parent[u] = parent[parent[u]]
                u = parent[u]
            return u

        for a, b in zip(ca[heavy].tolist(), cb[heavy].tolist()):
            ra, rb = find(int(comp[a])), find(int(comp[b]))
            if ra == rb:
                continue
            pa = pts[start[a] : start[a] + count[a]]
            pb = pts[start[b] : start[b] + count[b]]
            pa = pa[_box_distance(pa, pb) <= radius]  # only points near the other cell's bounding box can link
            pb = pb[_box_distance(pb, pa) <= radius] if len(pa) else pb[:0]
            if len(pb) and (distances(pa[:, None, :], pb[None, :, :]) <= radius).any():
                parent[ra] = rb
        comp = np.array([find(int(c)) for c in comp.tolist()], dtype=np.int64)
    out = np.empty(n, dtype=np.int64)
    out[order] = comp[point_cell]
    return out


def _box_distance(points: np.ndarray, other: np.ndarray) -> np.ndarray:
    """``[A]`` distance of each of ``points [A, 2]`` to the bounding box of ``other [B, 2]`` (``B >= 1``): a lower
    bound of its distance to every point of ``other``."""
    gap = np.maximum(np.maximum(other.min(axis=0) - points, points - other.max(axis=0)), 0.0)
    return np.sqrt((gap * gap).sum(axis=1))


def _lowest_member_labels(component: np.ndarray) -> np.ndarray:
    """``[N]`` labels 0..G-1 of the components ``component [N]``, numbered in order of their lowest member."""
    _, first, inverse = np.unique(component, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[inverse.reshape(-1)]
