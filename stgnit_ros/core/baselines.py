"""Constant-velocity baselines: CVM (K=1) and CVM-3 (a fan of three paths)."""

from __future__ import annotations

import numpy as np

from stgnit_ros.config import T_PRED
from stgnit_ros.core.history import last_observed


def cvm(history: np.ndarray, t_pred: int = T_PRED) -> np.ndarray:
    """Constant velocity from the last two observed positions (gap-aware).

    Args:
        history: ``[T_obs, N, 2]`` with NaN gaps.

    Returns:
        ``[1, T_pred, N, 2]``: the last observed position moved on by the velocity
        between the last two observed positions (divided by the steps between
        them); a track seen once stands still.
    """
    last, vel = last_observed(history)
    steps = np.arange(1, t_pred + 1, dtype=np.float64)[:, None, None]
    return (last[None] + steps * vel[None])[None]


def rotate_about(paths: np.ndarray, centres: np.ndarray, angle: float) -> np.ndarray:
    """Rotate ``paths [T, N, 2]`` about ``centres [N, 2]`` by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    rel = paths - centres[None]
    return centres[None] + np.stack([c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], axis=-1)


def cvm_fan(history: np.ndarray, angle: float, t_pred: int = T_PRED) -> np.ndarray:
    """CVM-3: ``[3, T_pred, N, 2]``, the CVM path and two turned by ``+-angle`` (radians)."""
    base = cvm(history, t_pred)[0]
    last, _ = last_observed(history)
    return np.stack([base, rotate_about(base, last, angle), rotate_about(base, last, -angle)])


def fit_fan_angle(
    histories: list[np.ndarray],
    futures: list[np.ndarray],
    scored: list[np.ndarray],
    candidates: np.ndarray | None = None,
) -> float:
    """Angle (radians) of the CVM-3 fan that minimises minADE_3 on training windows."""
    if candidates is None:
        candidates = np.deg2rad(np.arange(2.0, 41.0, 2.0))
    best_angle, best_err = float(candidates[0]), np.inf
    for angle in candidates:
        total, count = 0.0, 0
        for h, f, m in zip(histories, futures, scored):
            if not m.any():
                continue
            pred = cvm_fan(h[:, m], float(angle), f.shape[0])
            err = np.linalg.norm(pred - f[None, :, m], axis=-1).mean(axis=1).min(axis=0)
            total += err.sum()
            count += len(err)
        err = total / max(count, 1)
        if err < best_err:
            best_angle, best_err = float(angle), err
    return best_angle
