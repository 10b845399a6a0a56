"""Neighbour search and the graph's edge layout, in numpy (no torch, no scipy).

- :func:`pairs_within` / :class:`GridIndex`: pairs of 2-D points within a radius, from a uniform
  grid of cells of the radius' size (each point is compared with the points of its own and the
  eight surrounding cells only), exact distances. Used by the DBSCAN ordering, the spatial scene
  groups, the obstacle-node choice and the edge radius.
- :func:`connected_pairs`: the network's edges of a batch of scenes (the numpy twin of
  ``core.model.connected_pairs``, which training uses on torch tensors).
- :class:`Neighbours` / :func:`neighbour_slots`: the edges as a dense, masked table of each
  receiving node's neighbours (``[R, D]``, ``D`` the largest in-degree), the layout the
  network's graph convolution reads: gathers only, no scatter over repeated indices.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Below this many points a full distance matrix is cheaper than the grid.
_BRUTE_FORCE_POINTS = 96
#: The half stencil of neighbouring cells (the other half is found from the other side).
_HALF_STENCIL = ((0, 0), (0, 1), (1, -1), (1, 0), (1, 1))
#: Pedestrian pairs of the last few scenes, by their exact inputs: the second pass of a tick asks for the same
#: pedestrians' pairs again (only its obstacle nodes are new), and gets them without a second search.
_PEDESTRIAN_PAIRS: OrderedDict[bytes, tuple[np.ndarray, np.ndarray]] = OrderedDict()
_PEDESTRIAN_PAIRS_KEPT = 8
_PEDESTRIAN_PAIRS_LOCK = threading.Lock()


@dataclass
class Neighbours:
    """Each receiving node's incoming edges as a dense table (numpy or torch arrays alike).

    Attributes:
        edge_slot: ``[R, D]`` int64, the edge (row of the ``[P, T, C]`` edge tensor) in slot ``d`` of
            receiving node ``r`` (flat ``b * N + i``); ``P`` for an empty slot.
        sender: ``[R, D]`` int64, the flat sending node of that edge (0 for an empty slot).
        mask: ``[R, D]`` bool, which slots hold an edge. ``D >= 1`` (one empty slot when no edge).
    """

    edge_slot: Any
    sender: Any
    mask: Any


def neighbour_slots(pairs: np.ndarray, b: int, n: int) -> Neighbours:
    """:class:`Neighbours` of the edges ``pairs [P, 3]`` (b, i, j): i receives from j; ``R = b * n`` rows.

    The slots of a row hold its edges in pair order.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 3)
    p = len(pairs)
    rows = b * n
    row = pairs[:, 0] * n + pairs[:, 1]
    col = pairs[:, 0] * n + pairs[:, 2]
    order = np.argsort(row, kind="stable")
    r_sorted = row[order]
    deg = np.bincount(row, minlength=rows)
    d = max(1, int(deg.max()) if p else 1)
    start = np.cumsum(deg) - deg
    k = np.arange(p) - start[r_sorted]
    edge_slot = np.full((rows, d), p, dtype=np.int64)
    sender = np.zeros((rows, d), dtype=np.int64)
    edge_slot[r_sorted, k] = order
    sender[r_sorted, k] = col[order]
    return Neighbours(edge_slot, sender, edge_slot < p)


def distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances of the rows of ``a`` and ``b`` (same shape ``[..., D]``), in their dtype."""
    diff = a - b
    return np.sqrt((diff * diff).sum(axis=-1))


def compress_cells(coord: np.ndarray, gap: int) -> np.ndarray:
    """``[N]`` int64 cell coordinates along one axis (``coord [N]``, whole numbers) with every gap of ``gap`` or more
    between occupied coordinates shortened to ``gap``: cells less than ``gap`` apart (a stencil of that reach) keep
    their offsets, cells farther apart stay so, and the coordinates span less than ``gap * N`` whatever the points'
    spread (a glitch at 1e12 m cannot overflow the linear cell keys built from them)."""
    values, inverse = np.unique(np.asarray(coord, dtype=np.float64), return_inverse=True)
    compact = np.concatenate([[0.0], np.cumsum(np.minimum(np.diff(values), float(gap)))])
    return compact[inverse.reshape(-1)].astype(np.int64)


def cell_pairs(start_a: np.ndarray, count_a: np.ndarray, start_b: np.ndarray, count_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (index in a, index in b) of the cell pairs ``q``: ``start_a[q] + u`` x ``start_b[q] + v``."""
    tot = count_a * count_b
    total = int(tot.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    q = np.repeat(np.arange(len(tot)), tot)
    within = np.arange(total) - np.repeat(np.cumsum(tot) - tot, tot)
    nb = count_b[q]
    return start_a[q] + within // nb, start_b[q] + within % nb


class GridIndex:
    """Static 2-D points bucketed into square cells of side ``size`` (built once, queried many times).

    ``points [M, 2]`` finite. :meth:`query` finds, for query points, every indexed point within a
    radius ``<= size`` (it looks at the 3 x 3 cells around each query point).
    """

    def __init__(self, points: np.ndarray, size: float) -> None:
        self.points = np.asarray(points).reshape(-1, 2)
        self.size = float(size)
        cells = np.floor(self.points / self.size).astype(np.int64)
        self._order = np.lexsort((cells[:, 1], cells[:, 0]))
        sorted_cells = cells[self._order]
        if len(sorted_cells):
            change = np.ones(len(sorted_cells), dtype=bool)
            change[1:] = (sorted_cells[1:] != sorted_cells[:-1]).any(axis=1)
            self._start = np.flatnonzero(change)
            self._count = np.diff(np.append(self._start, len(sorted_cells)))
            self._cells = sorted_cells[self._start]  # [U, 2] lexicographic
        else:
            self._start = self._count = np.zeros(0, dtype=np.int64)
            self._cells = np.zeros((0, 2), dtype=np.int64)
        u = self._cells
        self._lo = (u.min(axis=0) - 1) if len(u) else np.zeros(2, dtype=np.int64)
        self._span = (u.max(axis=0) - self._lo + 2) if len(u) else np.ones(2, dtype=np.int64)
        self._keys = (u[:, 0] - self._lo[0]) * self._span[1] + (u[:, 1] - self._lo[1])  # increasing

    def _find(self, cells: np.ndarray) -> np.ndarray:
        """``[Q]`` index of each of ``cells [Q, 2]`` among the occupied cells, -1 where empty."""
        if len(self._keys) == 0 or len(cells) == 0:
            return np.full(len(cells), -1, dtype=np.int64)
        rel = cells - self._lo
        inside = ((rel >= 0) & (rel < self._span)).all(axis=1)
        key = np.clip(rel[:, 0], 0, self._span[0] - 1) * self._span[1] + np.clip(rel[:, 1], 0, self._span[1] - 1)
        pos = np.minimum(np.searchsorted(self._keys, key), len(self._keys) - 1)
        return np.where(inside & (self._keys[pos] == key), pos, -1)

    def query(self, points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(index [E], query [E], distance [E])``: every indexed point within ``radius`` of one of
        ``points [Q, 2]`` (finite), with its distance (computed in the points' dtype)."""
        if radius > self.size * (1 + 1e-9):
            raise ValueError(f"radius {radius} exceeds the cell size {self.size}")
        points = np.asarray(points).reshape(-1, 2)
        qcells = np.floor(points / self.size).astype(np.int64)
        out_i, out_q = [], []
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                found = self._find(qcells + np.array([dx, dy]))
                hit = np.flatnonzero(found >= 0)
                if len(hit) == 0:
                    continue
                cell = found[hit]
                ia, iq = cell_pairs(self._start[cell], self._count[cell], hit, np.ones(len(hit), dtype=np.int64))
                out_i.append(ia)
                out_q.append(iq)
        if not out_i:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty, np.zeros(0, dtype=points.dtype)
        ia, iq = np.concatenate(out_i), np.concatenate(out_q)
        idx = self._order[ia]
        dist = distances(self.points[idx].astype(points.dtype, copy=False), points[iq])
        keep = dist <= radius
        return idx[keep], iq[keep], dist[keep]


def cell_runs(cells: np.ndarray, reach: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The points of integer ``cells [N, 2]`` sorted by cell, as runs: ``(order, start, count, key, span)``.

    ``order [N]`` sorts the points by cell (lexicographic); the u-th occupied cell holds sorted points
    ``start[u] : start[u] + count[u]``; ``key [U]`` (increasing) numbers each occupied cell on a grid of row
    length ``span[1]`` padded by ``reach`` cells on every side, so that the cell ``(dx, dy)`` away (``|dx|, |dy| <=
    reach``) has key ``key + dx * span[1] + dy``.
    """
    n = len(cells)
    order = np.lexsort((cells[:, 1], cells[:, 0]))
    sc = cells[order]
    change = np.ones(n, dtype=bool)
    change[1:] = (sc[1:] != sc[:-1]).any(axis=1)
    start = np.flatnonzero(change)
    count = np.diff(np.append(start, n))
    ucell = sc[start]
    lo = ucell.min(axis=0) - reach
    span = ucell.max(axis=0) - lo + reach + 1
    key = (ucell[:, 0] - lo[0]) * span[1] + (ucell[:, 1] - lo[1])
    return order, start, count, key, span


def pairs_within(points: np.ndarray, radius: float, groups: np.ndarray | None = None) -> np.ndarray:
    """``[E, 2]`` int64, every pair ``i < j`` of ``points [N, D]`` (finite, ``D >= 2``) at Euclidean
    distance ``<= radius`` (all ``D`` coordinates; the grid uses the first two), lexicographic.
    ``groups [N]`` int (optional): only pairs within the same group (e.g. the same time step).

    The distance is computed in the points' dtype.
    """
    points = np.asarray(points)
    n = len(points)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    if n <= _BRUTE_FORCE_POINTS or radius <= 0:
        i, j = np.triu_indices(n, 1)
        keep = distances(points[i], points[j]) <= radius
        if groups is not None:
            keep &= groups[i] == groups[j]
        return np.stack([i[keep], j[keep]], axis=1).astype(np.int64)
    cells = np.floor(points[:, :2] / radius)
    if groups is not None:  # groups far apart in cell space: no stencil reaches from one to another
        x = compress_cells(cells[:, 0], 2)
        cells[:, 0] = x + np.asarray(groups, dtype=np.int64) * (int(x.max()) + 3)
    cells = np.stack([compress_cells(cells[:, k], 2) for k in range(2)], axis=1)
    order, start, count, key, span = cell_runs(cells, 1)
    out_i, out_j = [], []
    for dx, dy in _HALF_STENCIL:
        target = key + dx * span[1] + dy
        pos = np.minimum(np.searchsorted(key, target), len(key) - 1)
        a = np.flatnonzero(key[pos] == target)
        if len(a) == 0:
            continue
        bcell = pos[a]
        ia, ib = cell_pairs(start[a], count[a], start[bcell], count[bcell])
        if dx == 0 and dy == 0:
            keep = ia < ib
            ia, ib = ia[keep], ib[keep]
        out_i.append(order[ia])
        out_j.append(order[ib])
    i, j = np.concatenate(out_i), np.concatenate(out_j)
    keep = distances(points[i], points[j]) <= radius
    i, j = i[keep], j[keep]
    lo_ij, hi_ij = np.minimum(i, j), np.maximum(i, j)
    srt = np.lexsort((hi_ij, lo_ij))
    return np.stack([lo_ij[srt], hi_ij[srt]], axis=1).astype(np.int64)


def connected_pairs(
    features: np.ndarray,
    codes: np.ndarray,
    node_mask: np.ndarray,
    is_obstacle: np.ndarray,
    radius: float | None,
    obstacle_radius: float | None = None,
    min_pedestrians: int = 0,
    use_codes: bool = True,
) -> np.ndarray:
    """``[P, 3]`` int64 (b, i, j), lexicographic: the edges of a batch, as ``core.model.connected_pairs``.

    Real nodes, not self, not obstacle-obstacle; with ``radius`` (metres) only pairs within it at
    some step where both are observed (``obstacle_radius`` for pedestrian-obstacle pairs, None =
    ``radius``), in scenes with at least ``min_pedestrians`` pedestrians (the others fully connected).
    Without ``use_codes`` every step of a real node counts (a gap is its zero-padded position).

    Args:
        features: ``[B, T, N, 4]`` float32 (positions are ``[..., :2]``); codes: ``[B, T, N, 4]``.
        node_mask, is_obstacle: ``[B, N]`` bool.
    """
    if obstacle_radius is None:
        obstacle_radius = radius
    b, t_len, n = features.shape[:3]
    out = []
    for s in range(b):
        real = np.flatnonzero(node_mask[s])
        if len(real) < 2:
            continue
        obst = is_obstacle[s, real]
        peds, obsts = real[~obst], real[obst]
        crowded = min_pedestrians <= 0 or len(peds) >= min_pedestrians
        limited = crowded and (radius is not None or obstacle_radius is not None)
        if not limited:
            i, j = np.meshgrid(real, real, indexing="ij")
            keep = (i != j) & ~(is_obstacle[s, i] & is_obstacle[s, j])
            pair_i, pair_j = i[keep], j[keep]
        else:
            pair_i, pair_j = _limited_pairs(features[s], codes[s], node_mask[s], peds, obsts, radius, obstacle_radius, use_codes)
        if len(pair_i):
            out.append(np.stack([np.full(len(pair_i), s), pair_i, pair_j], axis=1))
    if not out:
        return np.zeros((0, 3), dtype=np.int64)
    pairs = np.concatenate(out).astype(np.int64)
    return pairs[np.lexsort((pairs[:, 2], pairs[:, 1], pairs[:, 0]))]


def _limited_pairs(
    features: np.ndarray, codes: np.ndarray, real: np.ndarray, peds: np.ndarray, obsts: np.ndarray,
    radius: float | None, obstacle_radius: float | None, use_codes: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Directed pairs (i, j) of one scene with the radii (``features [T, N, 4]``, ``codes [T, N, 4]``):
    every step at once (the points of all steps in one search, paired within their step)."""
    seen = codes[..., 0] > 0 if use_codes else np.broadcast_to(real[None], codes.shape[:2])
    pos = features[..., :2]
    n = features.shape[1]
    keys = []  # undirected pairs as i * N + j with i < j in node index
    for a, other, r in ((peds, peds, radius), (peds, obsts, obstacle_radius)):
        if len(a) == 0 or len(other) == 0:
            continue
        if r is None:  # no limit for this kind of pair: every pair, seen together or not
            i, j = np.meshgrid(a, other, indexing="ij")
            keep = i != j
            keys.append(np.minimum(i[keep], j[keep]) * n + np.maximum(i[keep], j[keep]))
            continue
        rr = np.float32(r)
        if other is a:
            i, j = _pedestrian_pairs(pos, seen, a, rr)
            keys.append(i * n + j)
            continue
        ta, ka = np.nonzero(seen[:, a])  # (step, pedestrian) of every observed position
        if len(ta) == 0:
            continue
        # obstacle nodes are static and seen at every step: their positions at the last step
        so = other[seen[-1, other]]
        if len(so) == 0:
            continue
        ia, iq, _ = GridIndex(pos[-1, so], max(float(rr), 1e-6)).query(pos[ta, a[ka]], rr)
        i, j = a[ka[iq]], so[ia]
        keys.append(np.minimum(i, j) * n + np.maximum(i, j))
    if not keys:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    und = np.unique(np.concatenate(keys))
    lo, hi = und // n, und % n
    return np.concatenate([lo, hi]), np.concatenate([hi, lo])


def _pedestrian_pairs(pos: np.ndarray, seen: np.ndarray, peds: np.ndarray, radius: np.float32) -> tuple[np.ndarray, np.ndarray]:
    """``(i [E], j [E])``, ``i < j``, each pair once: the pedestrians ``peds`` (node indices) within ``radius`` of each
    other at some step where both are seen (``pos [T, N, 2]``, ``seen [T, N]``). Remembered by the exact inputs for
    the last ``_PEDESTRIAN_PAIRS_KEPT`` scenes (read-only results)."""
    key = b"".join((radius.tobytes(), peds.astype(np.int64).tobytes(), np.ascontiguousarray(pos[:, peds]).tobytes(),
                    np.ascontiguousarray(seen[:, peds]).tobytes()))
    with _PEDESTRIAN_PAIRS_LOCK:
        hit = _PEDESTRIAN_PAIRS.get(key)
        if hit is not None:
            _PEDESTRIAN_PAIRS.move_to_end(key)
            return hit
    ta, ka = np.nonzero(seen[:, peds])  # (step, pedestrian) of every observed position
    if len(ta):
        pr = pairs_within(pos[ta, peds[ka]], radius, groups=ta)
        a, b = peds[ka[pr[:, 0]]], peds[ka[pr[:, 1]]]
        span = int(peds.max()) + 1
        und = np.unique(np.minimum(a, b) * span + np.maximum(a, b))
        out = (und // span, und % span)
    else:
        out = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    for arr in out:
        arr.setflags(write=False)
    with _PEDESTRIAN_PAIRS_LOCK:
        _PEDESTRIAN_PAIRS[key] = out
        while len(_PEDESTRIAN_PAIRS) > _PEDESTRIAN_PAIRS_KEPT:
            _PEDESTRIAN_PAIRS.popitem(last=False)
    return out
