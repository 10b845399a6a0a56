"""Track histories with gaps, the prediction condition and gap-aware velocities.

A history is an array ``[T_obs, N, 2]`` of positions in metres; NaN marks an
unobserved step. Step ``T_obs - 1`` is ``t0``, the latest step.
"""

from __future__ import annotations

import numpy as np

from stgnit_ros.config import MIN_OBSERVED


def observed_mask(history: np.ndarray) -> np.ndarray:
    """``[T, N]`` bool: True where a position is observed (finite in x and y)."""
    return np.isfinite(history).all(axis=-1)


def prediction_condition(history: np.ndarray, min_observed: int = MIN_OBSERVED) -> np.ndarray:
    """``[N]`` bool: observed at the latest step and at ``min_observed``+ steps.

    The paper's rule ("more than 2" of the 8 history steps), so a new track is
    predicted after 1.2 s rather than 3.2 s.
    """
    obs = observed_mask(history)
    return obs[-1] & (obs.sum(axis=0) >= min_observed)


def complete_condition(history: np.ndarray) -> np.ndarray:
    """``[N]`` bool: observed at every history step (the ``f`` condition)."""
    return observed_mask(history).all(axis=0)


def zero_filled_velocities(history: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions and per-step displacements with the paper's zeroing rule.

    Args:
        history: ``[T, N, 2]`` positions, NaN where unobserved.

    Returns:
        positions ``[T, N, 2]``: unobserved steps are 0.
        velocities ``[T, N, 2]``: ``p_t - p_{t-1}`` where both steps are observed,
        else 0 (an unobserved step has velocity 0, and so has the step after it;
        the first step has none).
        observed ``[T, N]`` bool.
    """
    obs = observed_mask(history)
    pos = np.where(obs[..., None], history, 0.0)
    vel = np.zeros_like(pos)
    both = obs[1:] & obs[:-1]
    vel[1:] = np.where(both[..., None], pos[1:] - pos[:-1], 0.0)
    return pos, vel, obs


def last_observed(history: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Last observed position and last velocity of each track.

    Returns ``([N, 2] position (NaN if never observed), [N, 2] displacement per
    step between its last two observed positions divided by their step gap, 0 if
    only one observation)``.
    """
    obs = observed_mask(history)
    t_len, n = obs.shape
    steps = np.arange(t_len)[:, None]
    last_idx = np.where(obs, steps, -1).max(axis=0)
    masked = np.where(obs, steps, -1)
    masked_last = np.where(masked == last_idx[None, :], -1, masked)
    prev_idx = masked_last.max(axis=0)
    cols = np.arange(n)
    last = np.full((n, 2), np.nan)
    ok = last_idx >= 0
    last[ok] = history[last_idx[ok], cols[ok]]
    vel = np.zeros((n, 2))
    has_prev = prev_idx >= 0
    gap = (last_idx - prev_idx)[has_prev].astype(float)
    vel[has_prev] = (history[last_idx[has_prev], cols[has_prev]] - history[prev_idx[has_prev], cols[has_prev]]) / gap[:, None]
    return last, vel
