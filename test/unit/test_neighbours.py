"""``core/neighbours.py``: the grid neighbour search equals brute force, the numpy edges equal the torch ones
training uses, and the neighbour tables equal the torch builder's.

Breaks caught: a pair missed across a cell border or in a negative cell, a pair listed twice or
with i >= j, a radius applied to the wrong kind of pair or at a step where a node is unseen,
slots of a receiver in another row or order.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stgnit_ros.core.graph import build_scene, collate, collate_arrays
from stgnit_ros.core.model import connected_pairs as torch_pairs
from stgnit_ros.core.model import neighbours_from_pairs
from stgnit_ros.core.neighbours import GridIndex, connected_pairs, neighbour_slots, pairs_within
from test.conftest import walking_scene


def _brute(points: np.ndarray, radius: float) -> set[tuple[int, int]]:
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    i, j = np.nonzero(np.triu(d <= radius, 1))
    return set(zip(i.tolist(), j.tolist()))


@pytest.mark.parametrize("dims", [2, 4])
@pytest.mark.parametrize("n", [5, 97, 600])
def test_pairs_within_equal_brute_force(n: int, dims: int) -> None:
    rng = np.random.default_rng(n + dims)
    pts = rng.uniform(-20, 20, (n, dims)) * np.array([1.0, 1.0, 0.3, 0.3][:dims])
    pts[: n // 4, :2] = np.round(pts[: n // 4, :2])  # points on cell borders
    for r in (0.5, 1.0, 3.0):
        got = pairs_within(pts, r)
        assert (got[:, 0] < got[:, 1]).all()
        assert len({tuple(p) for p in got.tolist()}) == len(got)
        assert {tuple(p) for p in got.tolist()} == _brute(pts, r)
        assert np.array_equal(got, got[np.lexsort((got[:, 1], got[:, 0]))])


def test_pairs_within_with_far_glitches_equal_brute_force() -> None:
    """Markers millions of kilometres away among more points than the brute-force path takes, alone and grouped by
    step. Breaks caught: linear cell keys that overflow int64 (pairs of the crowd missed)."""
    rng = np.random.default_rng(5)
    for _ in range(30):
        pts = rng.uniform(-60, 60, (150, 2))
        pts[rng.integers(0, 150, 6)] = rng.uniform(-1e12, 1e12, (6, 2))
        groups = rng.integers(0, 3, 150)
        i, j = np.triu_indices(150, 1)
        near = np.sqrt(((pts[i] - pts[j]) ** 2).sum(axis=1)) <= 4.0
        np.testing.assert_array_equal(pairs_within(pts, 4.0), np.stack([i[near], j[near]], axis=1))
        same = near & (groups[i] == groups[j])
        np.testing.assert_array_equal(pairs_within(pts, 4.0, groups=groups), np.stack([i[same], j[same]], axis=1))


def test_grid_index_query_equals_brute_force() -> None:
    rng = np.random.default_rng(4)
    base, query = rng.uniform(-6, 6, (300, 2)), rng.uniform(-7, 7, (250, 2))
    for r in (0.4, 0.8):
        idx, q, dist = GridIndex(base, 0.8).query(query, r)
        d = np.linalg.norm(base[:, None] - query[None], axis=-1)
        want = set(zip(*np.nonzero(d <= r)))
        assert set(zip(idx.tolist(), q.tolist())) == {(int(a), int(b)) for a, b in want}
        np.testing.assert_allclose(dist, d[idx, q], rtol=0, atol=1e-12)


@pytest.mark.parametrize("use_codes", [True, False])
def test_numpy_edges_equal_the_torch_edges(use_codes: bool) -> None:
    scenes = []
    for k, n in enumerate((3, 30, 60, 1)):
        hist, _ = walking_scene(n, seed=k, gap_prob=0.3)
        hist = hist * (1.0 + k)  # sparser scenes
        rng = np.random.default_rng(k)
        obst = rng.uniform(-6, 6, (5 * k, 2)) if k else None
        scenes.append(build_scene(hist, np.ones(n, dtype=bool), obst))
    arrays, tensors = collate_arrays(scenes), collate(scenes)
    for radius, orad, min_peds in ((None, None, 0), (4.0, 2.0, 24), (2.0, None, 0), (None, 1.5, 0), (3.0, 1.0, 0)):
        got = connected_pairs(arrays.features, arrays.codes, arrays.node_mask, arrays.is_obstacle, radius, orad, min_peds, use_codes)
        want = torch_pairs(tensors, radius, orad, min_peds, use_codes).numpy()
        assert np.array_equal(got, want), (radius, orad, min_peds)


def test_second_pass_edges_reuse_the_pedestrian_pairs_and_equal_the_torch_edges() -> None:
    """A tick's two passes: the same pedestrians, then with obstacle nodes appended. The second call takes the
    pedestrian pairs remembered from the first (same inputs); both equal the torch definition, and a scene whose
    pedestrians moved (same shapes) gets its own pairs. Breaks caught: a remembered result used for other inputs
    (a key missing the positions, the seen steps, the indices or the radius), pairs renumbered for the wrong N."""
    from stgnit_ros.core import neighbours

    hist, _ = walking_scene(40, seed=3, gap_prob=0.2)
    moved = hist + np.linspace(0.0, 3.0, 40)[None, :, None]
    obst = np.random.default_rng(3).uniform(-6, 6, (12, 2))
    for h in (hist, hist, moved):
        for o in (None, obst):
            scene = build_scene(h, np.ones(h.shape[1], dtype=bool), o)
            arrays, tensors = collate_arrays([scene]), collate([scene])
            for radius, orad in ((4.0, 2.0), (2.0, 2.0)):
                got = connected_pairs(arrays.features, arrays.codes, arrays.node_mask, arrays.is_obstacle, radius, orad)
                neighbours._PEDESTRIAN_PAIRS.clear()
                fresh = connected_pairs(arrays.features, arrays.codes, arrays.node_mask, arrays.is_obstacle, radius, orad)
                want = torch_pairs(tensors, radius, orad).numpy()
                assert np.array_equal(got, want) and np.array_equal(fresh, want), (radius, orad, o is None)


def test_neighbour_tables_equal_the_torch_builder() -> None:
    rng = np.random.default_rng(7)
    b, n = 3, 9
    pairs = np.array([(s, i, j) for s in range(b) for i in range(n) for j in range(n) if i != j and rng.random() < 0.3])
    pairs = pairs[rng.permutation(len(pairs))]
    got = neighbour_slots(pairs, b, n)
    want = neighbours_from_pairs(torch.from_numpy(pairs), b, n)
    for name in ("edge_slot", "sender", "mask"):
        assert np.array_equal(getattr(got, name), getattr(want, name).numpy()), name
    rows = pairs[:, 0] * n + pairs[:, 1]
    for r in range(b * n):  # each row holds exactly its edges, in pair order
        assert got.edge_slot[r][got.mask[r]].tolist() == np.flatnonzero(rows == r).tolist()
    empty = neighbour_slots(np.zeros((0, 3), dtype=np.int64), 2, 4)
    assert empty.edge_slot.shape == (8, 1) and not empty.mask.any()
