"""Metrics per ``docs/conditions.md``: minADE_K, minFDE_K, points in obstacles."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stgnit_ros.core.obstacles import OccupancyMap


def min_ade_fde(pred: np.ndarray, truth: np.ndarray, k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-pedestrian minADE_K and minFDE_K (each minimised over the modes on its own).

    Args:
        pred: ``[K, T_pred, N, 2]`` predicted paths.
        truth: ``[T_pred, N, 2]`` ground truth (complete).
        k: use only the first ``k`` modes (K=1: the first, top-ranked mode).

    Returns:
        ``([N] minADE, [N] minFDE)`` in the units of the inputs.
    """
    if k is not None:
        pred = pred[:k]
    err = np.linalg.norm(pred - truth[None], axis=-1)  # [K, T, N]
    return err.mean(axis=1).min(axis=0), err[:, -1].min(axis=0)


def share_in_obstacles(grid: OccupancyMap, points: np.ndarray) -> float:
    """Share of ``points [..., 2]`` (finite ones) that lie in occupied cells."""
    pts = np.asarray(points).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        return 0.0
    return float(grid.contains_occupied(pts).mean())


@dataclass
class ErrorTally:
    """Pedestrian-weighted running means of ADE and FDE."""

    ade_sum: float = 0.0
    fde_sum: float = 0.0
    n: int = 0
    n_incomplete: int = 0

    def add(self, ade: np.ndarray, fde: np.ndarray, incomplete: np.ndarray | None = None) -> None:
        self.ade_sum += float(np.sum(ade))
        self.fde_sum += float(np.sum(fde))
        self.n += int(np.size(ade))
        if incomplete is not None:
            self.n_incomplete += int(np.sum(incomplete))

    @property
    def ade(self) -> float:
        return self.ade_sum / self.n if self.n else float("nan")

    @property
    def fde(self) -> float:
        return self.fde_sum / self.n if self.n else float("nan")
