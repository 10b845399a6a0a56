"""A synthetic crowd and map for the benchmarks: walkers in a square with occlusion gaps, pillars and walls."""

from __future__ import annotations

import math

import numpy as np

from stgnit_ros.core.obstacles import OccupancyMap

MAP_RESOLUTION = 0.1


class Crowd:
    """``n`` walkers in a square of side ``sqrt(n / density)`` m, reflected at its edges.

    Speeds about 1.2 m/s with slow random turns; each walker is occluded for a
    whole 0.4 s step with probability ``gap_prob`` (so histories have gaps).
    """

    def __init__(self, n: int, density: float, seed: int, gap_prob: float = 0.1) -> None:
        self.rng = np.random.default_rng(seed)
        self.n = n
        self.side = math.sqrt(n / density)
        self.pos = self.rng.uniform(0.0, self.side, (n, 2))
        heading = self.rng.uniform(0.0, 2 * np.pi, n)
        speed = np.clip(self.rng.normal(1.2, 0.25, n), 0.3, 2.0)
        self.vel = np.stack([np.cos(heading), np.sin(heading)], axis=1) * speed[:, None]
        self.gap_prob = gap_prob
        self.hidden = np.zeros(n, dtype=bool)

    def step(self, dt: float) -> None:
        turn = self.rng.normal(0.0, 0.15 * math.sqrt(dt), self.n)
        c, s = np.cos(turn), np.sin(turn)
        self.vel = np.stack([c * self.vel[:, 0] - s * self.vel[:, 1], s * self.vel[:, 0] + c * self.vel[:, 1]], axis=1)
        self.pos += self.vel * dt
        low, high = self.pos < 0.0, self.pos > self.side
        self.pos = np.where(low, -self.pos, np.where(high, 2 * self.side - self.pos, self.pos))
        self.vel = np.where(low | high, -self.vel, self.vel)

    def new_step(self) -> None:
        """A new 0.4 s step begins: draw who is occluded during it."""
        self.hidden = self.rng.random(self.n) < self.gap_prob

    def visible(self) -> tuple[np.ndarray, np.ndarray]:
        """``([V] ids, [V, 2] positions)`` of the walkers seen now."""
        ids = np.flatnonzero(~self.hidden)
        return ids, self.pos[ids]


def crowd_map(side: float, seed: int, frame_id: str = "map") -> OccupancyMap:
    """Pillars (0.3 m squares, one per 4 m^2) and a wall around a ``side`` m square, at 0.1 m cells."""
    rng = np.random.default_rng(seed + 1)
    margin = 2.0
    cells = int(math.ceil((side + 2 * margin) / MAP_RESOLUTION))
    occ = np.zeros((cells, cells), dtype=bool)
    occ[:3], occ[-3:], occ[:, :3], occ[:, -3:] = True, True, True, True
    n_pillars = max(8, int(side * side / 4.0))
    rc = rng.integers(int(margin / MAP_RESOLUTION), cells - int(margin / MAP_RESOLUTION) - 3, (n_pillars, 2))
    rows = (rc[:, 0, None] + np.arange(3)[None]).repeat(3, axis=1)
    cols = np.tile(rc[:, 1, None] + np.arange(3)[None], (1, 3))
    occ[rows.reshape(-1), cols.reshape(-1)] = True
    return OccupancyMap(occ, MAP_RESOLUTION, np.array([-margin, -margin]), frame_id)


def cells_near(grid: OccupancyMap, points: np.ndarray, distance: float) -> int:
    """Occupied cells of ``grid`` within ``distance`` of any of ``points [P, 2]``."""
    from scipy.spatial import cKDTree

    pts = points[np.isfinite(points).all(axis=1)]
    centres = grid.cell_centres()
    if len(pts) == 0 or len(centres) == 0:
        return 0
    d, _ = cKDTree(pts).query(centres, distance_upper_bound=distance)
    return int((d <= distance).sum())
