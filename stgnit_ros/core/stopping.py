"""Stop predicted paths at the first occupied cell of the map (our addition, ``ObstacleConfig.stop_at_obstacles``).

The network learns to steer from its obstacle nodes, but a planner must never
be told that a person walks through a wall. After the second pass, each
predicted path is followed from the track's t0 position: the first step whose
segment (from the previous point) touches an occupied cell, and every later
step, are replaced by the last point before it: the person is predicted to
stop in front of the obstacle. Segments are sampled at a quarter of the grid
resolution, so a path cannot jump a thin wall between two 0.4 s steps.
Only segments whose bounding box holds an occupied cell are sampled (the grid's
summed-area table, ``OccupancyMap.any_occupied_between``): the others cannot
touch one, so the result is the same as sampling every segment. Vectorised over
modes, steps, tracks and samples.
"""

from __future__ import annotations

import numpy as np

from stgnit_ros.core.obstacles import OccupancyMap

#: Samples per grid cell along a segment.
SAMPLES_PER_CELL = 4
#: Most samples per segment (a wild, very long segment is sampled more coarsely).
MAX_SAMPLES = 256
#: Bound on the sampled points of one vectorised chunk of segments.
_CHUNK_POINTS = 2_000_000
#: Margin of the segments' bounding boxes (metres) in the occupied-cell test.
_BOX_MARGIN_M = 1e-6


def stop_at_obstacles(paths: np.ndarray, start: np.ndarray, grid: OccupancyMap, transform: object | None = None) -> tuple[np.ndarray, int]:
    """Paths that stop before the first occupied cell.

    Args:
        paths: ``[K, T_pred, N, 2]`` predicted positions (NaN for tracks not predicted).
        start: ``[N, 2]`` t0 positions of the tracks (the first segment starts there).
        grid: the map; ``transform``: a ``core.transforms.Transform2D`` from the grid's frame to the
            paths' frame (None = the same frame).

    Returns:
        ``([K, T_pred, N, 2]`` stopped paths, number of paths that were stopped).
    """
    paths = np.asarray(paths, dtype=np.float64)
    k, t_len, n, _ = paths.shape
    if n == 0 or not grid.occupied.any():
        return paths, 0
    pts = paths if transform is None else transform.inverse().apply(paths.reshape(-1, 2)).reshape(paths.shape)
    st = np.asarray(start, dtype=np.float64) if transform is None else transform.inverse().apply(np.asarray(start, dtype=np.float64))
    prev = np.concatenate([np.broadcast_to(st[None, None], (k, 1, n, 2)), pts[:, :-1]], axis=1)  # [K, T, N, 2]
    seg = np.linalg.norm(pts - prev, axis=-1)
    finite = np.isfinite(seg)
    longest = float(seg[finite].max()) if finite.any() else 0.0
    samples = int(np.clip(np.ceil(longest * SAMPLES_PER_CELL / grid.resolution), 1, MAX_SAMPLES))
    frac = (np.arange(samples) + 1.0) / samples  # [S], the segment's end included
    blocked = np.zeros((k, t_len, n), dtype=bool)
    # The boxes are widened by a micrometre: a sample a + (b - a) * frac may round just past b.
    near = finite & grid.any_occupied_between(np.minimum(prev, pts) - _BOX_MARGIN_M, np.maximum(prev, pts) + _BOX_MARGIN_M)  # [K, T, N]
    a_all, b_all = prev[near], pts[near]  # [C, 2] the segments that may touch an occupied cell
    hits = np.zeros(len(a_all), dtype=bool)
    chunk = max(1, _CHUNK_POINTS // samples)
    for lo in range(0, len(a_all), chunk):
        a, b = a_all[lo : lo + chunk], b_all[lo : lo + chunk]
        along = a[:, None, :] + (b - a)[:, None, :] * frac[:, None]  # [c, S, 2]
        hits[lo : lo + chunk] = grid.contains_occupied(along).any(axis=-1)
    blocked[near] = hits
    hit = np.cumsum(blocked, axis=1) > 0  # [K, T, N]: this step or an earlier one crossed an obstacle
    if not hit.any():
        return paths, 0
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), t_len)  # [K, N] first blocked step
    # The point a stopped path holds: its last free point (t0 position when the first step is blocked).
    free_idx = np.clip(first - 1, 0, t_len - 1)
    held = np.take_along_axis(paths, free_idx[:, None, :, None].repeat(2, axis=-1), axis=1)[:, 0]  # [K, N, 2]
    held = np.where((first == 0)[..., None], np.asarray(start, dtype=np.float64)[None], held)
    out = np.where(hit[..., None], held[:, None], paths)
    return out, int((first < t_len).sum())
