"""The simulated LiDAR: a static 16-beam spinning sensor ray-cast against a scene.

Rays from the origin (the STCrowd rig's frame, the ground at
``-LidarConfig.height``) hit the ground, the obstacles (extruded polygons) and
the pedestrians (cylinders); a frame is float32 ``x, y, z, intensity`` points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stgnit_ros.data.sim_layout import Layout


@dataclass
class LidarConfig:
    """A static spinning LiDAR at the origin of the STCrowd frame.

    Attributes:
        height: sensor height above the ground (the ground is at z = -height).
        n_beams: vertical beams, evenly from ``min_elevation_deg`` to ``max_elevation_deg``.
        azimuth_step_deg: horizontal resolution.
        max_range: points farther than this (metres, 3D) are not returned.
        range_noise: standard deviation of the range noise (metres).
    """

    height: float = 1.2
    n_beams: int = 16
    min_elevation_deg: float = -15.0
    max_elevation_deg: float = 15.0
    azimuth_step_deg: float = 0.25
    max_range: float = 30.0
    range_noise: float = 0.01


def _static_segments(layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """``([K, 4] segments x0 y0 x1 y1, [K] heights)`` of the obstacles' outlines."""
    segs, heights = [], []
    for o in layout.obstacles:
        p = np.asarray(o.polygon)
        segs.append(np.concatenate([p, np.roll(p, -1, axis=0)], axis=1))
        heights.append(np.full(len(p), o.height))
    if not segs:
        return np.zeros((0, 4)), np.zeros(0)
    return np.concatenate(segs), np.concatenate(heights)


def _ray_segments(dirs: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """``[A, K]`` distance along unit rays ``dirs`` ``[A, 2]`` from the origin to segments ``[K, 4]`` (inf = miss)."""
    p = segs[:, :2]
    e = segs[:, 2:] - p
    denom = dirs[:, None, 0] * e[None, :, 1] - dirs[:, None, 1] * e[None, :, 0]  # cross(d, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (p[None, :, 0] * e[None, :, 1] - p[None, :, 1] * e[None, :, 0]) / denom  # cross(p, e) / cross(d, e)
        s = (p[None, :, 0] * dirs[:, None, 1] - p[None, :, 1] * dirs[:, None, 0]) / denom  # cross(p, d) / cross(d, e)
    ok = (np.abs(denom) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
    return np.where(ok, t, np.inf)


def _ray_circles(dirs: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """``[A, C]`` distance along unit rays from the origin to circles (centres ``[C, 2]``), inf = miss."""
    along = dirs @ centres.T  # [A, C]
    perp2 = (centres**2).sum(axis=1)[None, :] - along**2
    half = np.sqrt(np.maximum(radius**2 - perp2, 0.0))
    t = along - half
    return np.where((perp2 <= radius**2) & (t > 0), t, np.inf)


class LidarModel:
    """Ray-casts LiDAR frames of one layout (static segments precomputed)."""

    #: Intensity per surface kind: ground, obstacle, person.
    INTENSITY = (0.05, 0.6, 0.3)

    def __init__(self, layout: Layout, config: LidarConfig, person_radius: float = 0.22) -> None:
        self.config = config
        self.person_radius = person_radius
        az = np.radians(np.arange(0.0, 360.0, config.azimuth_step_deg))
        self.dirs = np.stack([np.cos(az), np.sin(az)], axis=1)  # [A, 2]
        self.tan_el = np.tan(np.radians(np.linspace(config.min_elevation_deg, config.max_elevation_deg, config.n_beams)))  # [B]
        segs, self.seg_heights = _static_segments(layout)
        self.seg_dist = _ray_segments(self.dirs, segs)  # [A, K]
        with np.errstate(divide="ignore"):
            ground = np.where(self.tan_el < 0, config.height / -self.tan_el, np.inf)
        self.ground_dist = ground  # [B]

    def frame(self, people: np.ndarray, people_heights: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """One frame: ``([M, 4] float32 points, [C] points hitting each person)``; ``people`` ``[C, 2]``."""
        cfg = self.config
        dist = np.concatenate([self.seg_dist, _ray_circles(self.dirs, people, self.person_radius)], axis=1)  # [A, K + C]
        tops = np.concatenate([self.seg_heights, people_heights])  # [K + C]
        z = cfg.height + dist[:, None, :] * self.tan_el[None, :, None]  # [A, B, K + C] height above ground at the hit
        hit = np.where((z >= 0) & (z <= tops[None, None, :]), dist[:, None, :], np.inf)
        first = hit.argmin(axis=2)  # [A, B]
        d_obj = np.take_along_axis(hit, first[..., None], axis=2)[..., 0]
        d = np.minimum(d_obj, self.ground_dist[None, :])
        kind = np.where(d_obj <= self.ground_dist[None, :], np.where(first < len(self.seg_heights), 1, 2), 0)
        cos_el = 1.0 / np.sqrt(1.0 + self.tan_el**2)
        rng3 = d / cos_el[None, :]
        ok = np.isfinite(d) & (rng3 <= cfg.max_range)
        noise = rng.normal(0.0, cfg.range_noise, d.shape) if cfg.range_noise > 0 else np.zeros(d.shape)
        rng3 = rng3 + noise
        a_idx, b_idx = np.nonzero(ok)
        r = rng3[a_idx, b_idx]
        horiz = r * cos_el[b_idx]
        pts = np.stack(
            [
                horiz * self.dirs[a_idx, 0],
                horiz * self.dirs[a_idx, 1],
                horiz * self.tan_el[b_idx],
                np.take(self.INTENSITY, kind[a_idx, b_idx]),
            ],
            axis=1,
        ).astype(np.float32)
        person = first[a_idx, b_idx] - len(self.seg_heights)
        person = person[(kind[a_idx, b_idx] == 2)]
        counts = np.bincount(person, minlength=len(people))
        return pts, counts
