"""Line of sight: what a static sensor sees of pedestrians among each other and an occupancy map.

- a sensor at a pose ``(x, y, yaw)`` sees pedestrians within ``range_m`` and
  inside a field of view ``fov_deg`` centred on ``yaw``;
- pedestrians are discs of radius ``ped_radius``; the sensor looks at
  ``n_rays`` points across each one's width (the centre alone for one ray), and
  a ray is blocked by any pedestrian *closer* than the target whose disc it
  crosses, or by occupied cells of an :class:`OccupancyMap` (sampled along the
  ray every ``ray_step`` metres, up to the target's own disc); the pedestrian
  is visible when at least ``min_visible_share`` of its rays are clear (a
  detector finds partly hidden people).

:func:`edge_sensor` places a sensor at a scene's edge. Turning the visibility
into tracks is :func:`stgnit_ros.data.occlusion.occlude`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stgnit_ros.core.history import observed_mask
from stgnit_ros.core.obstacles import OccupancyMap

#: Bound on the elements of one vectorised chunk (pairs or ray samples).
_CHUNK_ELEMENTS = 2_000_000


@dataclass
class Sensor:
    """A static range sensor in the recording's frame.

    Attributes:
        x, y: position in metres.
        yaw: heading of the field of view's centre, radians.
        range_m: maximum range in metres (centre distance).
        fov_deg: field of view in degrees (360 = all around).
    """

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    range_m: float = 20.0
    fov_deg: float = 360.0

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw", "range_m", "fov_deg"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"sensor {name} must be finite, got {getattr(self, name)}")
        if self.range_m <= 0:
            raise ValueError(f"sensor range_m must be > 0, got {self.range_m}")
        if not 0 < self.fov_deg <= 360:
            raise ValueError(f"sensor fov_deg must be in (0, 360], got {self.fov_deg}")

    @property
    def position(self) -> np.ndarray:
        """``[2]`` sensor position."""
        return np.array([self.x, self.y], dtype=np.float64)


@dataclass
class Visibility:
    """Per-observation outcome of the sensor model; all masks ``[S, P]`` bool.

    ``blocked_by_peds`` / ``blocked_by_map``: too few rays clear of pedestrians
    alone / of the map alone; ``blocked``: too few clear of both. The causes may
    overlap; ``visible`` is an observed position with none of them.
    """

    observed: np.ndarray
    out_of_range: np.ndarray
    out_of_fov: np.ndarray
    blocked_by_peds: np.ndarray
    blocked_by_map: np.ndarray
    blocked: np.ndarray
    visible: np.ndarray


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def sight_points(positions: np.ndarray, sensor_xy: np.ndarray, radius: float, n_rays: int) -> np.ndarray:
    """``[S, P, R, 2]`` points a sensor looks at on each pedestrian's disc.

    ``R = n_rays`` points evenly across the disc's width, perpendicular to the
    line of sight, at offsets from ``-0.8 r`` to ``+0.8 r`` (the centre alone
    for one ray). NaN where a position is NaN.
    """
    positions = np.asarray(positions, dtype=np.float64)
    rel = positions - sensor_xy
    dist = np.hypot(rel[..., 0], rel[..., 1])
    unit = rel / np.where(dist > 0, dist, 1.0)[..., None]
    normal = np.stack([-unit[..., 1], unit[..., 0]], axis=-1)
    offsets = np.linspace(-0.8, 0.8, n_rays) * radius if n_rays > 1 else np.zeros(1)
    return positions[..., None, :] + offsets[:, None] * normal[..., None, :]


def blocked_by_pedestrians(positions: np.ndarray, sensor_xy: np.ndarray, radius: float, n_rays: int = 1) -> np.ndarray:
    """``[S, P, R]`` bool: the ray to each sight point crosses a closer pedestrian's disc.

    Args:
        positions: ``[S, P, 2]`` positions, NaN = absent (absent pedestrians block nothing).
        sensor_xy: ``[2]`` sensor position.
        radius: disc radius of the pedestrians (metres).
        n_rays: sight points per pedestrian (:func:`sight_points`); 1 = the centre.

    A blocker must be closer to the sensor than the target's centre. Vectorised
    over steps and pairs: each step's observed pedestrians are packed into
    ``[S, N]`` (N = most present at one step) and the ``[S, N, R, N]`` ray/disc
    tests are done in chunks of steps.
    """
    positions = np.asarray(positions, dtype=np.float64)
    sensor_xy = np.asarray(sensor_xy, dtype=np.float64)
    n_steps, n_peds = positions.shape[:2]
    obs = observed_mask(positions)
    out = np.zeros((n_steps, n_peds, n_rays), dtype=bool)
    n_max = int(obs.sum(axis=1).max(initial=0))
    if n_max < 2 or radius <= 0:
        return out
    order = np.argsort(~obs, axis=1, kind="stable")[:, :n_max]  # [S, N] observed first
    valid = np.take_along_axis(obs, order, axis=1)
    packed = np.where(valid[..., None], np.take_along_axis(positions, order[..., None], axis=1), sensor_xy + 1.0)  # [S, N, 2]
    centre = packed - sensor_xy
    dist = np.hypot(centre[..., 0], centre[..., 1])  # [S, N]
    ray = sight_points(packed, sensor_xy, radius, n_rays) - sensor_xy  # [S, N, R, 2]
    ray_len = np.hypot(ray[..., 0], ray[..., 1])
    ray_len = np.where(ray_len > 0, ray_len, 1.0)
    chunk = max(1, _CHUNK_ELEMENTS // (n_max * n_max * n_rays))
    eye = np.eye(n_max, dtype=bool)[:, None, :]  # [N, 1, N]
    for s0 in range(0, n_steps, chunk):
        sl = slice(s0, s0 + chunk)
        q, ln, c, d, v = ray[sl], ray_len[sl], centre[sl], dist[sl], valid[sl]
        # target i (axis 1), its ray r (axis 2), blocker j (axis 3)
        along = np.einsum("sirk,sjk->sirj", q, c) / ln[..., None]
        cross = q[..., None, 0] * c[:, None, None, :, 1] - q[..., None, 1] * c[:, None, None, :, 0]
        perp = np.abs(cross) / ln[..., None]
        seg_dist = np.where(along >= 0, perp, d[:, None, None, :])
        closer = d[:, None, None, :] < d[:, :, None, None]
        hit = v[:, :, None, None] & v[:, None, None, :] & ~eye & closer & (seg_dist < radius)
        blocked = hit.any(axis=3)  # [s, N, R] in packed order
        rows = np.nonzero(blocked.any(axis=2))
        out[rows[0] + s0, order[sl][rows]] = blocked[rows]
    return out


def blocked_by_map(
    positions: np.ndarray,
    sensor_xy: np.ndarray,
    grid: OccupancyMap,
    radius: float = 0.0,
    n_rays: int = 1,
    step: float | None = None,
) -> np.ndarray:
    """``[S, P, R]`` bool: an occupied cell lies on the ray to each sight point.

    Args:
        positions: ``[S, P, 2]``, NaN = absent.
        sensor_xy: ``[2]`` sensor position; it must lie in a free cell.
        grid: the occupancy map.
        radius: pedestrian radius: the sight points (:func:`sight_points`) and
            where the ray stops (this far short of the sight point, the target's own disc).
        n_rays: sight points per pedestrian.
        step: sample spacing in metres (default a quarter of the grid resolution).

    Each ray is sampled at ``(k + 0.5) * step`` for ``k = 0, 1, ...``; a sample
    inside an occupied cell blocks.
    """
    positions = np.asarray(positions, dtype=np.float64)
    sensor_xy = np.asarray(sensor_xy, dtype=np.float64)
    if grid.contains_occupied(sensor_xy[None])[0]:
        raise ValueError(f"sensor at ({sensor_xy[0]:.2f}, {sensor_xy[1]:.2f}) lies in an occupied map cell; move it into free space")
    step = step or grid.resolution / 4.0
    obs = observed_mask(positions)
    out = np.zeros((*obs.shape, n_rays), dtype=bool)
    idx = np.nonzero(obs)
    if len(idx[0]) == 0 or not grid.occupied.any():
        return out
    rel = sight_points(positions[idx][None], sensor_xy, radius, n_rays)[0].reshape(-1, 2) - sensor_xy  # [M * R, 2]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    reach = dist - radius
    unit = rel / np.where(dist > 0, dist, 1.0)[:, None]
    n_samples = max(1, int(np.ceil(reach.max(initial=0.0) / step)))
    t = (np.arange(n_samples) + 0.5) * step  # [L]
    chunk = max(1, _CHUNK_ELEMENTS // n_samples)
    hit = np.zeros(len(dist), dtype=bool)
    for m0 in range(0, len(dist), chunk):
        sl = slice(m0, m0 + chunk)
        pts = sensor_xy + t[None, :, None] * unit[sl, None, :]  # [m, L, 2]
        inside = grid.contains_occupied(pts) & (t[None, :] < reach[sl, None])
        hit[sl] = inside.any(axis=1)
    out[idx] = hit.reshape(-1, n_rays)
    return out


def sensor_visibility(
    positions: np.ndarray,
    sensor: Sensor,
    ped_radius: float,
    grid: OccupancyMap | None,
    n_rays: int = 1,
    min_visible_share: float = 0.5,
    ray_step: float | None = None,
) -> Visibility:
    """The sensor model on ``[S, P, 2]`` positions (NaN = absent); see the module doc.

    A pedestrian in range and field of view is visible when at least
    ``min_visible_share`` of its ``n_rays`` sight rays are clear of other
    pedestrians and of occupied cells.
    """
    positions = np.asarray(positions, dtype=np.float64)
    obs = observed_mask(positions)
    rel = positions - sensor.position
    dist = np.hypot(rel[..., 0], rel[..., 1])
    out_of_range = obs & ~(dist <= sensor.range_m)
    if sensor.fov_deg >= 360:
        out_of_fov = np.zeros_like(obs)
    else:
        bearing = _wrap(np.arctan2(rel[..., 1], rel[..., 0]) - sensor.yaw)
        out_of_fov = obs & ~(np.abs(np.nan_to_num(bearing, nan=np.pi)) <= np.radians(sensor.fov_deg) / 2)
    peds = blocked_by_pedestrians(positions, sensor.position, ped_radius, n_rays)
    if grid is not None:
        walls = blocked_by_map(positions, sensor.position, grid, ped_radius, n_rays, ray_step)
    else:
        walls = np.zeros_like(peds)
    need = min_visible_share - 1e-9

    def hidden(blocked: np.ndarray) -> np.ndarray:
        return obs & ((~blocked).mean(axis=-1) < need)

    by_peds, by_map, by_any = hidden(peds), hidden(walls), hidden(peds | walls)
    visible = obs & ~out_of_range & ~out_of_fov & ~by_any
    return Visibility(obs, out_of_range, out_of_fov, by_peds, by_map, by_any, visible)


def edge_sensor(
    positions: np.ndarray, grid: OccupancyMap | None, range_m: float = 20.0, fov_deg: float = 360.0, sample_every: int = 5
) -> Sensor:
    """A sensor at the scene's edge that the map hides the least from.

    Candidates: the middles of the four sides of the positions' (``[S, P, 2]``)
    bounding box, each facing the box centre and moved towards it in 0.1 m
    steps while it lies in an occupied cell. The one with the most
    observations (every ``sample_every``-th step) in range, in view and not
    hidden by the map wins; ties go to the first (low y, high x, high y, low x).
    """
    positions = np.asarray(positions, dtype=np.float64)
    pts = positions.reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        raise ValueError("no observed positions: cannot place a sensor")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2
    sides = [np.array([centre[0], lo[1]]), np.array([hi[0], centre[1]]), np.array([centre[0], hi[1]]), np.array([lo[0], centre[1]])]
    sample = positions[::sample_every]
    best, best_seen = None, -1
    for pos in sides:
        toward = centre - pos
        length = float(np.hypot(*toward))
        unit = toward / length if length > 0 else np.zeros(2)
        if grid is not None:
            for _ in range(int(length / 0.1)):
                if not grid.contains_occupied(pos[None])[0]:
                    break
                pos = pos + 0.1 * unit
            if grid.contains_occupied(pos[None])[0]:
                continue
        sensor = Sensor(round(float(pos[0]), 3), round(float(pos[1]), 3), float(np.arctan2(unit[1], unit[0])), range_m, fov_deg)
        vis = sensor_visibility(sample, sensor, 0.0, grid)
        seen = int(vis.visible.sum())
        if seen > best_seen:
            best, best_seen = sensor, seen
    if best is None:
        raise ValueError("every candidate sensor position at the scene edge lies in an occupied cell; give --sensor X,Y,YAW_DEG")
    return best
