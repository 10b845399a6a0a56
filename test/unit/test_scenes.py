"""Spatial scene groups (``core/scenes.py``): the grid of cells gives the connected components of the pairs
within the radius, exactly, numbered as before (largest first, ties by lowest member).

Breaks caught: a pair across neighbouring cells missed (stencil too small, a cell pair skipped before its
cells were joined, the bounding-box pruning too strict), two points of a cell joined although farther apart
than the radius (cell side at or above radius / sqrt 2), pairs at exactly the radius treated as apart,
labels numbered differently from the all-pairs definition.
"""

from __future__ import annotations

import numpy as np

from stgnit_ros.core.scenes import spatial_groups


def _reference(points: np.ndarray, radius: float) -> np.ndarray:
    """The definition: components of the full distance matrix's pairs within ``radius``, largest first, ties by first member."""
    n = len(points)
    if n == 0 or radius <= 0:
        return np.zeros(n, dtype=np.int64)
    d = np.sqrt(((points[:, None, :] - points[None, :, :]) ** 2).sum(axis=-1))
    adj = d <= radius
    label = np.full(n, -1)
    comps = []
    for s in range(n):
        if label[s] >= 0:
            continue
        label[s] = len(comps)
        stack, members = [s], [s]
        while stack:
            u = stack.pop()
            for v in np.flatnonzero(adj[u] & (label < 0)).tolist():
                label[v] = label[s]
                stack.append(v)
                members.append(v)
        comps.append(len(members))
    counts = np.array(comps)
    order = np.lexsort((np.arange(len(counts)), -counts))  # components are numbered by first member already
    rank = np.empty(len(counts), dtype=np.int64)
    rank[order] = np.arange(len(counts))
    return rank[label]


def test_groups_equal_the_definition_on_random_crowds() -> None:
    """Uniform, clustered, lattice (pairs at exactly the radius and just beyond), dense clumps (heavy cell pairs)."""
    rng = np.random.default_rng(0)
    for trial in range(400):
        n = int(rng.integers(2, 260))
        radius = float(rng.choice([0.5, 3.0, 50.0]))
        kind = trial % 4
        if kind == 0:
            pts = rng.uniform(-5, 5, (n, 2)) * rng.uniform(0.1, 20) * radius
        elif kind == 1:
            pts = np.round(rng.uniform(-10, 10, (n, 2))) * radius * rng.choice([1.0, 1.0 + 1e-12, 0.7071])
        elif kind == 2:
            pts = rng.normal(0, 1, (n, 2)) * radius * 2 + rng.integers(0, 4, (n, 1)) * radius * 6
        else:
            clumps = rng.uniform(-4, 4, (4, 2)) * radius
            pts = clumps[rng.integers(0, 4, n)] + rng.normal(0, 0.05 * radius, (n, 2))
        np.testing.assert_array_equal(spatial_groups(pts, radius), _reference(pts, radius), err_msg=f"trial {trial}")


def test_concourse_groups_far_apart_stay_separate() -> None:
    """Four dense squares of 250 (the bench's concourse) 60 m apart with a 50 m split: four groups of 250."""
    rng = np.random.default_rng(1)
    side = np.sqrt(250 / 0.25)
    pts = np.concatenate([rng.uniform(0, side, (250, 2)) + np.array([k % 2, k // 2]) * (side + 60) for k in range(4)])
    labels = spatial_groups(pts, 50.0)
    assert np.bincount(labels).tolist() == [250, 250, 250, 250]
    np.testing.assert_array_equal(labels, _reference(pts, 50.0))


def test_far_glitches_do_not_break_the_groups() -> None:
    """Markers millions of kilometres away beside a crowd (more points than a brute-force search takes): each is a
    group of its own and the crowd's groups are those it has alone. Breaks caught: cell keys that overflow int64."""
    rng = np.random.default_rng(2)
    for _ in range(50):
        pts = rng.uniform(-60, 60, (150, 2))
        far = rng.integers(0, 150, 6)
        pts[far] = rng.uniform(-1e12, 1e12, (6, 2))
        np.testing.assert_array_equal(spatial_groups(pts, 50.0), _reference(pts, 50.0))
