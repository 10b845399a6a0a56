"""A synthetic crowd and map for the benchmarks: walkers in a square with occlusion gaps, pillars and walls."""

from __future__ import annotations

import math

import numpy as np

from stgnit_ros.core.neighbours import GridIndex
from stgnit_ros.core.obstacles import OccupancyMap

MAP_RESOLUTION = 0.1


class Crowd:
    """``n`` walkers in a square of side ``sqrt(n / density)`` m, reflected at its edges.

    Speeds about 1.2 m/s with slow random turns; each walker is occluded for a
    whole 0.4 s step with probability ``gap_prob`` (so histories have gaps).
    ``group_size`` (a station concourse): the walkers come in groups of that many, each
    group in its own square (same density) and the squares ``group_gap_m`` apart, so
    that the node predicts each group as a scene of its own (``scene_split_m``).
    """

    def __init__(self, n: int, density: float, seed: int, gap_prob: float = 0.1, group_size: int | None = None,
                 group_gap_m: float = 60.0) -> None:
        self.rng = np.random.default_rng(seed)
        self.n = n
        groups = 1 if not group_size else -(-n // group_size)
        size = n if groups == 1 else group_size
        self.square = math.sqrt(size / density)  # side of one group's square
        cols = math.ceil(math.sqrt(groups))
        pitch = self.square + (group_gap_m if groups > 1 else 0.0)
        g = np.arange(n) // size
        self.low = np.stack([(g % cols) * pitch, (g // cols) * pitch], axis=1).astype(float)  # [n, 2] corner of each walker's square
        self.side = (cols - 1) * pitch + self.square if groups > 1 else self.square
        self.groups = groups
        self.pos = self.low + self.rng.uniform(0.0, self.square, (n, 2))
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
        rel = self.pos - self.low
        low, high = rel < 0.0, rel > self.square
        self.pos = self.low + np.where(low, -rel, np.where(high, 2 * self.square - rel, rel))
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
    pts = points[np.isfinite(points).all(axis=1)]
    centres = grid.cell_centres()
    if len(pts) == 0 or len(centres) == 0 or distance <= 0:
        return 0
    idx, _, _ = GridIndex(centres, distance).query(pts, distance)
    return len(np.unique(idx))
