"""Tracker jitter taken out of the observed history before the network sees it (our option, ``ModelConfig.smooth_history``).

Each track is smoothed by a constant-velocity Kalman filter and a Rauch-Tung-Striebel pass back over the window
(per coordinate; state: position and displacement per step), with

- measurement noise from the track itself: the jitter ``sigma`` estimated from the anti-correlation of its
  consecutive second differences (:func:`jitter_sigma`; only runs of four observed steps count), less an optional
  dead band ``deadband``: ``R = max(sigma^2 - deadband^2, MIN_NOISE^2)``;
- process noise of a random acceleration of ``accel`` metres per step^2 (the discrete white-noise model:
  ``Q = accel^2 [[1/4, 1/2], [1/2, 1]]``).

A clean track (``sigma`` 0: smooth annotations, or real changes of pace) comes back as it went in, up to ``MIN_NOISE``; a jittered straight
walker or standing person gets its positions pulled onto a smooth path, so its last steps' displacement (what the
network's velocity features and two-point constant velocity read) is no longer the jitter's. Gaps are predicted
over and stay NaN. Vectorised over tracks; the loops run over the window's steps.
"""

from __future__ import annotations

import numpy as np

#: The measurement noise's floor (metres): a track without jitter is followed to within about this.
MIN_NOISE = 1e-3
#: Products of consecutive second differences a track needs for its own jitter estimate (below: treated as clean).
MIN_PRODUCTS = 2
#: The initial displacement-per-step uncertainty (metres per step) at a track's first observation.
INITIAL_SPEED_SD = 1.0


def jitter_sigma(history: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``history [T_obs, N, 2]`` -> ``[N]`` the jitter estimate per coordinate (metres), and ``[N]`` how many products
    it used (0: estimate 0).

    White position noise of ``sigma`` makes consecutive second differences ``d[t] = p[t] - 2 p[t-1] + p[t-2]``
    anti-correlated: ``E[d[t] d[t-1]] = -4 sigma^2`` per coordinate, whereas a walker's own changes of velocity
    correlate positively or not at all. So ``sigma^2 = max(0, -mean(d[t] . d[t-1]) / 8)`` over the observed runs
    (both coordinates): 0 for smooth annotations and for jerky but real motion, the jitter for a tracker's noise.
    """
    d2 = history[2:] - 2.0 * history[1:-1] + history[:-2]  # [T-2, N, 2]; NaN across gaps
    prod = (d2[1:] * d2[:-1]).sum(axis=-1)  # [T-3, N]
    ok = np.isfinite(prod)
    count = ok.sum(axis=0)
    mean = np.where(ok, prod, 0.0).sum(axis=0) / np.maximum(count, 1)
    return np.sqrt(np.maximum(-mean / 8.0, 0.0)), count


def smooth_history(history: np.ndarray, accel: float = 0.03, deadband: float = 0.0) -> np.ndarray:
    """``history [T_obs, N, 2]`` (NaN gaps) -> the same with each track's observed positions replaced by their
    Kalman / RTS smoothed estimates (module docstring; ``accel`` metres per step^2, ``deadband`` metres)."""
    history = np.asarray(history, dtype=np.float64)
    t_len, n, _ = history.shape
    observed = np.isfinite(history).all(axis=-1)  # [T, N]
    if n == 0 or t_len == 0:
        return history.copy()
    sigma, count = jitter_sigma(history)
    sigma = np.where(count >= MIN_PRODUCTS, sigma, 0.0)
    r = np.maximum(sigma * sigma - deadband * deadband, MIN_NOISE * MIN_NOISE)  # [N]
    f = np.array([[1.0, 1.0], [0.0, 1.0]])
    q = accel * accel * np.array([[0.25, 0.5], [0.5, 1.0]])
    x = np.zeros((n, 2, 2))  # [N, state (position, displacement), coordinate]
    p = np.zeros((n, 2, 2))  # [N, state, state] covariance (the same for both coordinates)
    started = np.zeros(n, dtype=bool)
    filtered, predicted = [], []
    for t in range(t_len):
        if t:
            x = np.einsum("ij,njd->nid", f, x)
            p = f @ p @ f.T + q
        predicted.append((x.copy(), p.copy()))
        obs = observed[t]
        z = np.where(obs[:, None], history[t], 0.0)  # [N, 2]
        first = obs & ~started
        x[first, 0], x[first, 1] = z[first], 0.0
        p[first] = 0.0
        p[first, 0, 0], p[first, 1, 1] = r[first], INITIAL_SPEED_SD**2
        update = obs & started
        gain = p[:, :, 0] / (p[:, 0, 0] + r)[:, None]  # [N, 2]
        x = np.where(update[:, None, None], x + gain[:, :, None] * (z - x[:, 0])[:, None, :], x)
        p = np.where(update[:, None, None], p - gain[:, :, None] * p[:, None, 0, :], p)
        started |= obs
        filtered.append((x.copy(), p.copy()))
    out = np.empty_like(history)
    xs = filtered[-1][0]
    out[-1] = xs[:, 0]
    for t in range(t_len - 2, -1, -1):
        xf, pf = filtered[t]
        xp, pp = predicted[t + 1]
        gain = pf @ f.T @ _inverse_2x2(pp)
        xs = xf + gain @ (xs - xp)
        out[t] = xs[:, 0]
    return np.where(observed[..., None], out, np.nan)


def _inverse_2x2(m: np.ndarray) -> np.ndarray:
    """``[N, 2, 2]`` -> inverses; 0 where singular (a track not yet observed at that step, whose gain does not matter:
    the step is a gap)."""
    det = m[:, 0, 0] * m[:, 1, 1] - m[:, 0, 1] * m[:, 1, 0]
    scale = np.where(np.abs(det) > 1e-18, 1.0 / np.where(det == 0.0, 1.0, det), 0.0)
    inv = np.empty_like(m)
    inv[:, 0, 0], inv[:, 1, 1] = m[:, 1, 1], m[:, 0, 0]
    inv[:, 0, 1], inv[:, 1, 0] = -m[:, 0, 1], -m[:, 1, 0]
    return inv * scale[:, None, None]
