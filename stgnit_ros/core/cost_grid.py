"""A graded predicted-cost grid: how likely and how soon a person is predicted at each cell.

Each predicted position (mode ``k`` of a track, ``t`` seconds ahead, up to ``horizon_s``) adds the cost
``max_value * p_k * exp(-t / decay_s)`` to every cell within ``radius_m`` of it (a stationary fallback: within
its own radius too); a cell keeps the largest cost that reaches it. ``p_k`` is the mode's probability (1 for a
fallback path), so a likely, near position costs most and an unlikely mode 4 s ahead little.

The grid covers the predicted positions (their bounding box plus the radius, cells aligned to multiples of
the resolution), at most ``size_m`` on a side: along an axis where they spread wider, around their median
position (an outlier far away cannot move it off the crowd); one free cell when nobody is predicted.

Values are ``nav_msgs/OccupancyGrid`` values: 0 (free) .. ``max_value`` (at most 98: Nav2's StaticLayer reads
99 as inscribed and 100 as lethal; with ``trinary_costmap: false`` it scales the rest to ``value / 100 * 254``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stgnit_ros.config import STEP_S
from stgnit_ros.core.service import TickResult
from stgnit_ros.core.service_config import ServiceConfig

#: Largest value a graded cell may take: 99 is Nav2's ``inscribed_obstacle_cost_value`` and 100 its lethal threshold.
MAX_GRADED_VALUE = 98


@dataclass
class CostGrid:
    """``values [H, W]`` int8 (row = y, column = x), cell ``(0, 0)``'s lower-left corner at ``origin [2]`` (m)."""

    values: np.ndarray
    origin: np.ndarray
    resolution: float

    def cost_at(self, xy: np.ndarray) -> np.ndarray:
        """``[N]`` values of the cells holding the points ``xy [N, 2]`` (0 outside the grid)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ij = np.floor((xy - self.origin) / self.resolution).astype(np.int64)
        h, w = self.values.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        out = np.zeros(len(xy), dtype=np.int64)
        out[inside] = self.values[ij[inside, 1], ij[inside, 0]]
        return out


def point_costs(t: np.ndarray, probability: np.ndarray, horizon_s: float, decay_s: float, max_value: int) -> np.ndarray:
    """``[N]`` cost (float, 0 .. ``max_value``) of points ``t [N]`` s ahead with mode probability ``probability [N]``;
    0 beyond ``horizon_s``."""
    t = np.asarray(t, dtype=np.float64)
    p = np.clip(np.nan_to_num(np.asarray(probability, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.where(t <= horizon_s + 1e-6, max_value * p * np.exp(-t / decay_s), 0.0)


def _disc(radius_cells: float) -> np.ndarray:
    """``[M, 2]`` integer offsets (dx, dy) of the cells whose centres lie within ``radius_cells`` of a cell's centre."""
    r = int(np.floor(radius_cells + 1e-9))
    d = np.arange(-r, r + 1)
    dx, dy = np.meshgrid(d, d)
    keep = dx**2 + dy**2 <= radius_cells**2 + 1e-9
    return np.stack([dx[keep], dy[keep]], axis=1)


def cost_grid(xy: np.ndarray, cost: np.ndarray, radius: np.ndarray, resolution: float, size_m: float) -> CostGrid:
    """The grid of points ``xy [N, 2]`` with costs ``cost [N]`` (0 .. 100) and radii ``radius [N]`` (m); see the module.

    Vectorised over the points: per distinct radius (the model's radius, and the stationary fallbacks'), the points
    are reduced to one per cell (its largest cost), and each offset of the radius' disc of cells then raises the
    cells it reaches (one gather, maximum and assignment per offset; within an offset the cells are distinct, so the
    assignment is exact), on the rounded values (int8: rounding and the clip to 0..100 commute with the maximum).
    The grid is padded by twice the largest disc, so no offset needs a bounds check; points
    farther than one disc outside it cannot reach it and are left out.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    cost = np.asarray(cost, dtype=np.float64).reshape(-1)
    radius = np.asarray(radius, dtype=np.float64).reshape(-1)
    use = (cost > 0) & np.isfinite(xy).all(axis=1)
    xy, cost, radius = xy[use], cost[use], radius[use]
    if not len(xy):
        return CostGrid(np.zeros((1, 1), dtype=np.int8), np.zeros(2), float(resolution))
    reach = float(radius.max()) + resolution
    lo, hi = xy.min(axis=0) - reach, xy.max(axis=0) + reach
    centre = (lo + hi) / 2
    wide = hi - lo > size_m  # spread wider than the grid: around the median position instead (an outlier cannot empty it)
    centre[wide] = np.median(xy[:, wide], axis=0)
    half = np.minimum((hi - lo) / 2, size_m / 2)
    origin = np.floor((centre - half) / resolution) * resolution
    shape = np.maximum(np.ceil((centre + half - origin) / resolution).astype(np.int64), 1)  # (W, H)
    w, h = int(shape[0]), int(shape[1])
    cell = np.floor((xy - origin) / resolution).astype(np.int64)  # [N, 2] (ix, iy)
    radii = np.unique(radius)
    discs = [_disc(r / resolution + 1e-6) for r in radii.tolist()]  # each [M, 2]
    reach_cells = max(int(np.abs(d).max()) for d in discs)
    margin = 2 * reach_cells  # a reaching point's disc stays inside the padded grid
    pw, ph = w + 2 * margin, h + 2 * margin
    flat = np.zeros(pw * ph, dtype=np.int8)
    reaches = ((cell >= -reach_cells) & (cell < shape + reach_cells)).all(axis=1)
    key = (cell[:, 1] + margin) * pw + (cell[:, 0] + margin)  # [N] flat cell in the padded grid
    for r, offsets in zip(radii.tolist(), discs):
        rows = np.flatnonzero(reaches & (radius == r))
        if not len(rows):
            continue
        order = np.argsort(key[rows], kind="stable")
        k = key[rows][order]
        start = np.flatnonzero(np.concatenate([[True], k[1:] != k[:-1]]))
        k, v = k[start], np.maximum.reduceat(cost[rows][order], start)  # [U] distinct cells, their largest cost
        v = np.clip(np.round(v), 0, 100).astype(np.int8)  # rounding and clipping are monotone: they commute with max
        for shift in (offsets[:, 1] * pw + offsets[:, 0]).tolist():
            target = k + shift
            flat[target] = np.maximum(flat[target], v)
    values = np.ascontiguousarray(flat.reshape(ph, pw)[margin : margin + h, margin : margin + w])
    return CostGrid(values, origin, float(resolution))


def tick_cost_grid(result: TickResult, config: ServiceConfig) -> CostGrid:
    """The cost grid of one tick's model paths (every published mode) and fallbacks, per ``config``'s ``cost_grid_*``."""
    n_modes, t_pred, n_tracks, _ = result.paths.shape
    steps = int(np.clip(np.floor(config.cost_grid_horizon_s / STEP_S + 1e-6), 1, t_pred))
    t = np.arange(1, steps + 1) * STEP_S  # [T]
    prob = np.asarray(result.probabilities, dtype=np.float64)[:n_modes].reshape(n_modes, n_tracks)
    prob = np.where(np.isfinite(prob), prob, 1.0 / max(n_modes, 1))
    xy = result.paths[:, :steps].transpose(0, 2, 1, 3).reshape(-1, 2)  # [K * P * T, 2]
    cost = point_costs(np.broadcast_to(t, (n_modes, n_tracks, steps)).reshape(-1),
                       np.repeat(prob.reshape(-1), steps), config.cost_grid_horizon_s, config.cost_grid_decay_s,
                       config.cost_grid_max_value)
    fb_paths = np.asarray(result.fallback_paths, dtype=np.float64)
    n_fb = fb_paths.shape[1] if fb_paths.ndim == 3 else 0
    fb_xy = fb_paths[:steps].transpose(1, 0, 2).reshape(-1, 2) if n_fb else np.zeros((0, 2))
    fb_cost = point_costs(np.tile(t, n_fb), np.ones(n_fb * steps), config.cost_grid_horizon_s, config.cost_grid_decay_s,
                          config.cost_grid_max_value)
    fb_radius = np.repeat(np.maximum(np.asarray(result.fallback_radius, dtype=np.float64).reshape(-1), config.cost_grid_radius_m),
                          steps) if n_fb else np.zeros(0)
    return cost_grid(np.concatenate([xy, fb_xy]), np.concatenate([cost, fb_cost]),
                     np.concatenate([np.full(len(xy), config.cost_grid_radius_m), fb_radius]),
                     config.cost_grid_resolution_m, config.cost_grid_size_m)
