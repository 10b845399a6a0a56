"""The wall and column scenarios of ``stgnit-scenarios`` (what they measure: the CLI's help,
:mod:`stgnit_ros.tools.scenarios`).

Scenes are deterministic (seeded); see :func:`wall_scene` and :func:`column_scene`; :func:`blocked_shares`
scores a predictor on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from stgnit_ros.config import STEP_S, T_OBS, T_PRED
from stgnit_ros.core.baselines import cvm
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.predictor import TwoPassPredictor, stopped

#: Grid resolution of the scenario maps (m), as a typical Nav2 map.
RESOLUTION = 0.05


@dataclass
class Scenario:
    """One scenario scene.

    Attributes:
        name: label; history: ``[T_OBS, N, 2]`` world positions (complete histories);
        grid: the map given to the predictor; blocked: ``f(points [..., 2]) -> [...] bool``, the points
        that count as at or beyond the obstacle.
    """

    name: str
    history: np.ndarray
    grid: OccupancyMap
    blocked: Any


def _grid(extent: float, occupied: Any) -> OccupancyMap:
    """A square grid ``[-extent, extent]^2`` with the cells whose centres satisfy ``occupied(x, y)``."""
    n = int(round(2 * extent / RESOLUTION))
    centres = -extent + (np.arange(n) + 0.5) * RESOLUTION
    x, y = np.meshgrid(centres, centres)  # row = y, column = x
    return OccupancyMap(occupied(x, y), RESOLUTION, np.array([-extent, -extent]), "map")


def _walkers(starts: np.ndarray, velocity: np.ndarray, seed: int) -> np.ndarray:
    """``[T_OBS, N, 2]`` straight walks ending at ``starts`` at t0, with 2 cm noise."""
    rng = np.random.default_rng(seed)
    steps = (np.arange(T_OBS) - (T_OBS - 1))[:, None, None]
    return starts[None] + steps * velocity[None] * STEP_S + rng.normal(0.0, 0.02, (T_OBS, len(starts), 2))


def wall_scene(seed: int = 0, n: int = 6, speed: float = 1.3) -> Scenario:
    """A 0.3 m thick wall across the walkway at x = 3 m (y in [-6, 6]); ``n`` walkers at x in
    [-0.5, 0.5] at t0, heading +x at ``speed`` (m/s): constant velocity crosses the wall in 2-3 s."""
    rng = np.random.default_rng(seed)
    starts = np.stack([rng.uniform(-0.5, 0.5, n), np.linspace(-3.0, 3.0, n) + rng.uniform(-0.2, 0.2, n)], axis=1)
    heading = rng.uniform(-0.1, 0.1, n)
    vel = speed * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    wall_x = 3.0
    grid = _grid(10.0, lambda x, y: (np.abs(x - wall_x - 0.15) <= 0.15) & (np.abs(y) <= 6.0))
    return Scenario("wall", _walkers(starts, vel, seed), grid, lambda p: (p[..., 0] >= wall_x) & (np.abs(p[..., 1]) <= 6.0))


def column_scene(seed: int = 0, n: int = 4, speed: float = 1.3, radius: float = 0.6) -> Scenario:
    """A round column of ``radius`` at (3, 0); ``n`` walkers 3-4 m before it, aimed at it."""
    rng = np.random.default_rng(seed)
    angles = np.linspace(-np.pi, np.pi, n, endpoint=False) + rng.uniform(-0.1, 0.1, n)
    dist = rng.uniform(3.0, 4.0, n)
    centre = np.array([3.0, 0.0])
    starts = centre + dist[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    vel = speed * (centre - starts) / dist[:, None]
    grid = _grid(10.0, lambda x, y: (x - centre[0]) ** 2 + (y - centre[1]) ** 2 <= radius**2)
    return Scenario("column", _walkers(starts, vel, seed), grid, lambda p: np.linalg.norm(p - centre, axis=-1) <= radius)


def scenarios(seeds: int = 10) -> list[Scenario]:
    """Every scenario scene: ``seeds`` wall scenes and ``seeds`` column scenes."""
    return [wall_scene(s) for s in range(seeds)] + [column_scene(s) for s in range(seeds)]


def blocked_shares(predictor: TwoPassPredictor, scenes: list[Scenario]) -> dict[str, dict[str, float]]:
    """Per scenario name: share of predicted points at or beyond the obstacle for ``stgnit`` (two passes, as
    configured), ``stgnit_learned`` (the second pass without the stop layer of core/stopping.py),
    ``stgnit_first_pass`` and ``cvm``, and the mean number of obstacle nodes used."""
    out: dict[str, dict[str, list[float]]] = {}
    histories = [s.history for s in scenes]
    # One prediction without the stop layer, then stopped as the predictor would (if configured).
    nodes = [ObstacleNodes(s.grid, predictor.config.obstacles) for s in scenes]
    learned = predictor.without_stop_layer().predict_many(histories, nodes)
    stop = predictor.stops_at_obstacles()
    preds = [stopped(lr, h, g) if stop else lr for lr, h, g in zip(learned, histories, nodes)]
    for s, pr, lr in zip(scenes, preds, learned):
        acc = out.setdefault(s.name, {"stgnit": [0, 0], "stgnit_learned": [0, 0], "stgnit_first_pass": [0, 0], "cvm": [0, 0],
                                      "obstacle_nodes": [0, 0]})
        for key, paths in (("stgnit", pr.paths), ("stgnit_learned", lr.paths), ("stgnit_first_pass", pr.first_pass),
                           ("cvm", cvm(s.history, T_PRED))):
            pts = paths[:, :, pr.predicted].reshape(-1, 2)
            acc[key][0] += int(s.blocked(pts).sum())
            acc[key][1] += len(pts)
        acc["obstacle_nodes"][0] += len(pr.obstacles)
        acc["obstacle_nodes"][1] += 1
    return {name: {k: v[0] / max(v[1], 1) for k, v in acc.items()} for name, acc in out.items()}
