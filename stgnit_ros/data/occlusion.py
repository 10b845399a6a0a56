"""Egocentric occlusion: the line-of-sight sensor model plus plain random removal.

Turns top-down trajectories (every pedestrian at every step, ``[S, P, 2]`` with
NaN where unobserved) into what a sensor-mounted tracker would report:

- the sensor model (:mod:`stgnit_ros.data.line_of_sight`) hides pedestrians
  out of range, out of the field of view, or behind other pedestrians or
  occupied map cells;
- on top, a share ``drop_share`` of the remaining observations is removed at
  random (independently per observation, from ``seed``), the ``p-c`` style.

A pedestrian that is not visible at a step is missing from the tracks at that
step; the ground truth keeps it. :func:`history_stats` counts how many of the
8-step histories the node would predict from are incomplete.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from stgnit_ros.config import MIN_OBSERVED, T_OBS
from stgnit_ros.core.history import observed_mask
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.data.line_of_sight import Sensor, Visibility, sensor_visibility


@dataclass
class OcclusionConfig:
    """What is removed from the tracks.

    Attributes:
        sensor: the line-of-sight model, or None (no egocentric occlusion).
        ped_radius: pedestrians are discs of this radius (metres) for blocking.
        n_rays: sight rays per pedestrian, across its width (1 = the centre only).
        min_visible_share: visible when at least this share of the rays is clear.
        drop_share: share of the observations left after the sensor model that is removed at random.
        seed: seed of the random removal.
        ray_step: spacing of map samples along a line of sight (metres); None = a quarter of the grid resolution.
    """

    sensor: Sensor | None = None
    ped_radius: float = 0.25
    n_rays: int = 5
    min_visible_share: float = 0.4
    drop_share: float = 0.0
    seed: int = 0
    ray_step: float | None = None

    def __post_init__(self) -> None:
        if not self.ped_radius >= 0:
            raise ValueError(f"ped_radius must be >= 0, got {self.ped_radius}")
        if self.n_rays < 1:
            raise ValueError(f"n_rays must be >= 1, got {self.n_rays}")
        if not 0.0 < self.min_visible_share <= 1.0:
            raise ValueError(f"min_visible_share must be in (0, 1], got {self.min_visible_share}")
        if not 0.0 <= self.drop_share < 1.0:
            raise ValueError(f"drop_share must be in [0, 1), got {self.drop_share}")
        if self.ray_step is not None and not self.ray_step > 0:
            raise ValueError(f"ray_step must be > 0, got {self.ray_step}")

    def to_dict(self) -> dict:
        """Plain dict (for bag metadata)."""
        return asdict(self)


@dataclass
class OcclusionResult:
    """Tracks as the sensor reports them.

    Attributes:
        tracks: ``[S, P, 2]`` ground truth with hidden and dropped observations set to NaN.
        visibility: the sensor model's masks (all True ``visible`` where there is no sensor).
        dropped: ``[S, P]`` bool, removed by the random removal.
        counts: observation counts per cause (for reports).
    """

    tracks: np.ndarray
    visibility: Visibility
    dropped: np.ndarray
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def removed(self) -> np.ndarray:
        """``[S, P]`` bool: observed in the ground truth, missing from the tracks."""
        return self.visibility.observed & ~observed_mask(self.tracks)


def random_removal(observed: np.ndarray, share: float, seed: int) -> np.ndarray:
    """``[S, P]`` bool: each observed entry of ``observed`` ``[S, P]`` removed with probability ``share``.

    Deterministic: the draw is one ``default_rng(seed).random(observed.shape)``.
    """
    if share <= 0:
        return np.zeros(observed.shape, dtype=bool)
    draw = np.random.default_rng(seed).random(observed.shape)
    return observed & (draw < share)


def occlude(positions: np.ndarray, config: OcclusionConfig, grid: OccupancyMap | None = None) -> OcclusionResult:
    """Apply the sensor model and the random removal to ground-truth positions ``[S, P, 2]``."""
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[-1] != 2:
        raise ValueError(f"positions must be [S, P, 2], got shape {positions.shape}")
    obs = observed_mask(positions)
    if config.sensor is not None:
        vis = sensor_visibility(positions, config.sensor, config.ped_radius, grid, config.n_rays, config.min_visible_share, config.ray_step)
    else:
        none = np.zeros_like(obs)
        vis = Visibility(obs, none, none, none, none, none, obs.copy())
    dropped = random_removal(vis.visible, config.drop_share, config.seed)
    keep = vis.visible & ~dropped
    tracks = np.where(keep[..., None], positions, np.nan)
    counts = {
        "observations_gt": int(obs.sum()),
        "observations_tracks": int(keep.sum()),
        "hidden_out_of_range": int(vis.out_of_range.sum()),
        "hidden_out_of_fov": int(vis.out_of_fov.sum()),
        "hidden_by_pedestrians": int(vis.blocked_by_peds.sum()),
        "hidden_by_map": int(vis.blocked_by_map.sum()),
        "hidden_total": int((obs & ~vis.visible).sum()),
        "dropped_random": int(dropped.sum()),
    }
    return OcclusionResult(tracks, vis, dropped, counts)


@dataclass
class HistoryStats:
    """Histories the node would predict from (``p`` rule) and how many are incomplete.

    Attributes:
        predicted: (step, pedestrian) pairs whose ``T_OBS``-step history ending
            at the step meets the prediction condition (observed at t0 and at
            ``MIN_OBSERVED``+ steps).
        incomplete: those among them with at least one unobserved history step.
    """

    predicted: int
    incomplete: int

    @property
    def share(self) -> float:
        """Incomplete share of the predicted histories (0 when there are none)."""
        return self.incomplete / self.predicted if self.predicted else 0.0


def history_stats(tracks: np.ndarray, t_obs: int = T_OBS, min_observed: int = MIN_OBSERVED) -> HistoryStats:
    """Count predicted and incomplete ``t_obs``-step histories in ``tracks`` ``[S, P, 2]``.

    Every step t0 >= ``t_obs - 1`` ends one history per pedestrian.
    """
    obs = observed_mask(np.asarray(tracks, dtype=np.float64))
    if obs.shape[0] < t_obs:
        return HistoryStats(0, 0)
    csum = np.concatenate([np.zeros((1, obs.shape[1]), dtype=np.int64), np.cumsum(obs, axis=0)])
    counts = csum[t_obs:] - csum[:-t_obs]  # [S - t_obs + 1, P]: observed steps in the window ending at t0
    predicted = obs[t_obs - 1 :] & (counts >= min_observed)
    incomplete = predicted & (counts < t_obs)
    return HistoryStats(int(predicted.sum()), int(incomplete.sum()))
