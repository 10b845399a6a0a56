"""Occupancy grids and static obstacle nodes.

An :class:`OccupancyMap` holds an occupancy grid as an array plus resolution and
origin (the world position of the corner of cell ``[0, 0]``, as in
``nav_msgs/OccupancyGrid``; rows go along +y, columns along +x). It is converted
once per new grid into pooled obstacle points; :class:`ObstacleNodes` then picks,
per prediction, the points within ``obstacle_distance`` of any first-pass predicted point,
nearest first, capped at ``max_obstacle_nodes``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stgnit_ros.config import ObstacleConfig
from stgnit_ros.core.neighbours import GridIndex


@dataclass
class OccupancyMap:
    """A 2D occupancy grid.

    Attributes:
        occupied: ``[H, W]`` bool, True = obstacle (row r, column c).
        resolution: metres per cell (> 0).
        origin: ``[2]`` world x, y of the outer corner of cell ``[0, 0]``.
        frame_id: the frame the grid is expressed in.
        values: ``[H, W]`` the OccupancyGrid values it was made from (-1..100), when known:
            a new ``occupied_threshold`` is applied to them without a new message.
    """

    occupied: np.ndarray
    resolution: float
    origin: np.ndarray
    frame_id: str = ""
    values: np.ndarray | None = None
    _table: tuple[np.ndarray, int] | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.occupied = np.asarray(self.occupied, dtype=bool)
        if self.occupied.ndim != 2:
            raise ValueError(f"occupied must be 2-D, got shape {self.occupied.shape}")
        if not np.isfinite(self.resolution) or self.resolution <= 0:
            raise ValueError(f"resolution must be > 0, got {self.resolution}")
        self.origin = np.asarray(self.origin, dtype=np.float64).reshape(2)
        if not np.isfinite(self.origin).all():
            raise ValueError(f"origin must be finite, got {self.origin}")

    @classmethod
    def from_values(
        cls,
        values: np.ndarray,
        resolution: float,
        origin: np.ndarray,
        occupied_threshold: int = 65,
        frame_id: str = "",
    ) -> OccupancyMap:
        """From OccupancyGrid-style values ``[H, W]`` (-1 unknown = free, 0..100)."""
        values = np.asarray(values)
        return cls(values >= occupied_threshold, resolution, origin, frame_id, values)

    def with_threshold(self, occupied_threshold: int) -> OccupancyMap:
        """The same grid with obstacles at values >= ``occupied_threshold`` (itself when its values are unknown)."""
        if self.values is None:
            return self
        return OccupancyMap(self.values >= occupied_threshold, self.resolution, self.origin, self.frame_id, self.values)

    def cell_centres(self) -> np.ndarray:
        """``[M, 2]`` world centres of the occupied cells."""
        rows, cols = np.nonzero(self.occupied)
        return self.origin + (np.stack([cols, rows], axis=1) + 0.5) * self.resolution

    def occupied_table(self) -> tuple[np.ndarray, int]:
        """``(table [Hb + 1, Wb + 1] int32, b)``: the summed-area table of occupied cells pooled in
        ``b x b`` blocks (``table[r, c]`` = occupied cells in block rows ``< r`` and columns ``< c``);
        ``b`` is 1 (single cells) unless the grid has more than 4M cells, so the table stays under
        16 MB. Made once per grid (the first call; :class:`ObstacleNodes` makes it when a map is prepared), so
        ``occupied`` must not be edited in place afterwards (a new grid, e.g. :meth:`with_threshold`, gets its own)."""
        if self._table is None:
            h, w = self.occupied.shape
            b = max(1, int(np.ceil(np.sqrt(h * w / 4e6))))
            hb, wb = -(-h // b), -(-w // b)
            blocks = np.zeros((hb * b, wb * b), dtype=bool)
            blocks[:h, :w] = self.occupied
            counts = blocks.reshape(hb, b, wb, b).sum(axis=(1, 3), dtype=np.int32)
            table = np.zeros((hb + 1, wb + 1), dtype=np.int32)
            np.cumsum(np.cumsum(counts, axis=0, dtype=np.int32), axis=1, dtype=np.int32, out=table[1:, 1:])
            self._table = (table, b)
        return self._table

    def any_occupied_between(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """``[...]`` bool: whether any occupied cell lies in the cell range spanned by the world
        boxes ``[lo, hi]`` (``[..., 2]`` corners, x and y). Conservative: a True box may hold an
        occupied cell only in a block it touches (``b > 1``); a False box holds none, so no point
        in it is occupied (:meth:`contains_occupied`). Non-finite boxes are True."""
        table, b = self.occupied_table()
        hb, wb = table.shape[0] - 1, table.shape[1] - 1
        lo_c = np.floor((np.asarray(lo, dtype=np.float64) - self.origin) / (self.resolution * b))
        hi_c = np.floor((np.asarray(hi, dtype=np.float64) - self.origin) / (self.resolution * b))
        finite = np.isfinite(lo_c).all(axis=-1) & np.isfinite(hi_c).all(axis=-1)
        lo_c = np.where(finite[..., None], lo_c, 0.0)
        hi_c = np.where(finite[..., None], hi_c, 0.0)
        outside = (hi_c[..., 0] < 0) | (hi_c[..., 1] < 0) | (lo_c[..., 0] >= wb) | (lo_c[..., 1] >= hb)
        c0, r0 = (np.clip(lo_c[..., k], 0, (wb, hb)[k] - 1).astype(np.int64) for k in range(2))
        c1, r1 = (np.clip(hi_c[..., k], 0, (wb, hb)[k] - 1).astype(np.int64) for k in range(2))
        count = table[r1 + 1, c1 + 1] - table[r0, c1 + 1] - table[r1 + 1, c0] + table[r0, c0]
        return ~finite | (~outside & (count > 0))

    def contains_occupied(self, points: np.ndarray) -> np.ndarray:
        """``[...]`` bool: which world points ``[..., 2]`` fall inside occupied cells."""
        points = np.asarray(points, dtype=np.float64)
        idx = np.floor((points - self.origin) / self.resolution)
        ok = np.isfinite(idx).all(axis=-1)
        idx = np.where(ok[..., None], idx, -1).astype(np.int64)
        col, row = idx[..., 0], idx[..., 1]
        h, w = self.occupied.shape
        inside = ok & (row >= 0) & (row < h) & (col >= 0) & (col < w)
        out = np.zeros(points.shape[:-1], dtype=bool)
        out[inside] = self.occupied[row[inside], col[inside]]
        return out


def pooled_obstacle_points(grid: OccupancyMap, cell_size: float) -> np.ndarray:
    """``[M, 2]`` centroids of occupied cells pooled into ``cell_size`` squares."""
    centres = grid.cell_centres()
    if len(centres) == 0 or cell_size <= grid.resolution:
        return centres
    keys = np.floor((centres - grid.origin) / cell_size).astype(np.int64)
    # one linear key per pooled square (x-major, as np.unique(axis=0) orders them); bincount is 14x faster than
    # unique + add.at on a 4000 x 4000 grid and holds the GIL for milliseconds, not seconds (same sums, same order)
    linear = keys[:, 0] * (int(keys[:, 1].max()) + 1) + keys[:, 1]
    counts = np.bincount(linear)
    used = np.flatnonzero(counts)
    sums = np.stack([np.bincount(linear, weights=centres[:, d])[used] for d in range(2)], axis=1)
    return sums / counts[used][:, None]


class ObstacleNodes:
    """Selects static obstacle nodes near predicted paths from one grid.

    The grid is converted once (pooling); :meth:`select` is cheap. ``points`` are
    in the grid's frame; ``transform`` (a ``core.transforms.Transform2D`` from the
    grid's frame to the paths' frame, None = the same frame) is applied at
    selection: paths are mapped into the grid's frame, the chosen points back, so
    distances are the same as for a grid in the paths' frame and a moving
    transform (``map`` -> ``odom``) costs no reconversion.
    """

    def __init__(self, grid: OccupancyMap, config: ObstacleConfig | None = None, transform: Any = None) -> None:
        self.config = config or ObstacleConfig()
        self.grid = grid
        self.points = pooled_obstacle_points(grid, self.config.cell_size)
        grid.occupied_table()  # for the stop layer (core/stopping.py), made here with the pooling, not in a tick
        self.transform = transform
        self._cells: tuple[float, np.ndarray, np.ndarray] | None = None  # (od, origin, [M, 2] cell of each point), per od

    def _point_cells(self) -> tuple[np.ndarray, np.ndarray]:
        """``(origin [2], cells [M, 2])``: each point's cell of side ``od`` (made once per grid and od)."""
        od = max(float(self.config.obstacle_distance), 1e-6)
        if self._cells is None or self._cells[0] != od:
            origin = self.points.min(axis=0) if len(self.points) else np.zeros(2)
            self._cells = (od, origin, np.floor((self.points - origin) / od).astype(np.int64))
        return self._cells[1], self._cells[2]

    def select(self, path_points: np.ndarray) -> np.ndarray:
        """``[M, 2]`` obstacle points within ``obstacle_distance`` of any of ``path_points`` ``[P, 2]``.

        Nearest first (by distance to the closest path point), at most
        ``max_obstacle_nodes``; ties broken by position so the result is deterministic.
        """
        pts = np.asarray(path_points, dtype=np.float64).reshape(-1, 2)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if len(self.points) == 0 or len(pts) == 0 or self.config.max_obstacle_nodes <= 0:
            return np.zeros((0, 2))
        if self.transform is not None:
            return self.transform.apply(self._select(self.transform.inverse().apply(pts)))
        return self._select(pts)

    def _select(self, pts: np.ndarray) -> np.ndarray:
        od = max(float(self.config.obstacle_distance), 1e-6)
        origin, cells = self._point_cells()
        # A raster of the map's cells of side od (made per call, two cells of margin): the points whose cell is a
        # path point's cell or one of its 8 neighbours ...
        shape = cells.max(axis=0) + 5
        pc = np.floor((pts - origin) / od).astype(np.int64) + 2
        inside = ((pc >= 0) & (pc < shape)).all(axis=1)
        if not inside.any():
            return np.zeros((0, 2))
        pc = np.where(inside[:, None], pc, 0)
        marked = np.zeros(shape, dtype=bool)
        marked[pc[inside, 0], pc[inside, 1]] = True
        maybe = np.flatnonzero(_dilated(marked, 1)[cells[:, 0] + 2, cells[:, 1] + 2])
        if len(maybe) == 0:
            return np.zeros((0, 2))
        # ... then the exact nearest path point of each of them, within od. Only path points within two cells of one
        # of them can be (a pair within od is at most one cell apart; two leave room for rounding), so the others are
        # left out of the search.
        marked[:] = False
        marked[cells[maybe, 0] + 2, cells[maybe, 1] + 2] = True
        pts = pts[inside & _dilated(marked, 2)[pc[:, 0], pc[:, 1]]]
        _, iq, dist = GridIndex(pts, od).query(self.points[maybe], self.config.obstacle_distance)
        if len(iq) == 0:
            return np.zeros((0, 2))
        nearest = np.full(len(maybe), np.inf)
        np.minimum.at(nearest, iq, dist)  # per point, the distance of its nearest path point
        hit = np.flatnonzero(nearest <= self.config.obstacle_distance)
        cand, dist = maybe[hit], nearest[hit]
        order = np.lexsort((self.points[cand, 1], self.points[cand, 0], dist))
        return self.points[cand[order[: self.config.max_obstacle_nodes]]]


def _dilated(marked: np.ndarray, reach: int) -> np.ndarray:
    """``[H, W]`` bool: the cells of ``marked [H, W]`` and those within ``reach`` cells of one (both axes)."""
    h, w = marked.shape
    out = np.zeros_like(marked)
    for dx in range(-reach, reach + 1):
        for dy in range(-reach, reach + 1):
            out[max(dx, 0) : h + min(dx, 0), max(dy, 0) : w + min(dy, 0)] |= \
                marked[max(-dx, 0) : h + min(-dx, 0), max(-dy, 0) : w + min(-dy, 0)]
    return out
