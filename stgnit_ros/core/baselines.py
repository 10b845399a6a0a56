"""Constant-velocity baselines.

- ``cvm``: CVM (K = 1), the last two observed positions; ``cvm_fan``: CVM-3, that path and
  two turned by +-theta about the t0 position.
- ``lscv``: a line fitted by least squares to each track's last 4 observed steps
  (``core/motion.py``), continued from the fitted t0 position; ``lscv_fan``: LSCV-3, its
  +-theta fan (the same theta as CVM-3).
- ``stopped_paths``: any baseline's paths through the predictor's stop layer
  (``core/stopping.py``) on a scene with a map (CVM-3 stopped: ``cvm3_stop``), so the
  full pipeline is compared with a baseline that gets the same map and post-process.
"""

from __future__ import annotations

import numpy as np

from stgnit_ros.config import T_PRED
from stgnit_ros.core.history import last_observed
from stgnit_ros.core.motion import extrapolate, fit_motion
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.stopping import stop_at_obstacles

#: Observed steps (the most recent) that the LSCV line is fitted to.
LSCV_STEPS = 4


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


def lscv(history: np.ndarray, t_pred: int = T_PRED, steps: int = LSCV_STEPS) -> np.ndarray:
    """LSCV: ``[1, T_pred, N, 2]``, a least-squares line through each track's last ``steps`` observed
    positions (gaps skipped), continued at its fitted velocity from its fitted t0 position.
    A track seen once stands still at that position."""
    return extrapolate(fit_motion(history, last_observed=steps), t_pred)[None]


def lscv_fan(history: np.ndarray, angle: float, t_pred: int = T_PRED, steps: int = LSCV_STEPS) -> np.ndarray:
    """LSCV-3: ``[3, T_pred, N, 2]``, the LSCV path and two turned by ``+-angle`` (radians) about the fitted t0 position."""
    fit = fit_motion(history, last_observed=steps)
    return np.stack([extrapolate(fit, t_pred, a) for a in (0.0, angle, -angle)])


def stopped_paths(paths: np.ndarray, history: np.ndarray, grid: OccupancyMap | None) -> np.ndarray:
    """``paths [K, T_pred, N, 2]`` stopped before the first occupied cell of ``grid`` as the predictor's
    stop layer does (from each track's t0 position ``history[-1]``); unchanged without a map."""
    if grid is None:
        return paths
    return stop_at_obstacles(paths, history[-1], grid)[0]
