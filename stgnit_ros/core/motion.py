"""A motion model fitted per pedestrian to its observed history (gaps included).

Least-squares constant velocity: for each track, the line ``p(tau) = p0 + v tau``
that best fits its observed positions, ``tau`` the step index relative to t0
(``tau = 0`` at t0, negative before), unobserved steps simply left out. ``p0`` is
the fitted t0 position (not the last observation) and ``v`` the fitted
displacement per step, so tracker jitter on single observations is averaged out
instead of being carried into the velocity as by the two-point difference.

Optionally a constant turn rate ``omega`` (radians per step) from a least-squares
quadratic over the same points: ``omega = (v_q x a_q) / |v_q|^2`` with ``v_q`` and
``a_q`` the quadratic's velocity and acceleration at t0, clipped to
``MAX_TURN`` and 0 for slow tracks. A line fitted to an arc has the chord's heading,
that of the arc at the window's mean time ``-lag``; continued with a turn rate the
velocity is first turned on by ``omega * lag``.

Everything is vectorised over pedestrians (numpy here; :func:`fan_paths_torch` is
the same extrapolation in torch for the network's anchors).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the torch functions below import it when called: the runtime path imports no torch
    import torch

#: Largest fitted turn rate (radians per 0.4 s step, about 50 deg/s).
MAX_TURN = 0.35
#: Tracks slower than this (metres per step) get no turn rate.
MIN_TURN_SPEED = 0.1


@dataclass
class MotionFit:
    """Per-track fitted motion.

    Attributes:
        position: ``[N, 2]`` fitted t0 position (NaN where never observed).
        velocity: ``[N, 2]`` fitted displacement per step (0 with fewer than two observations).
        turn: ``[N]`` turn rate, radians per step (0 unless fitted with ``turn=True``).
        lag: ``[N]`` steps from the fitted points' mean time to t0 (>= 0).
        count: ``[N]`` observed points used.
    """

    position: np.ndarray
    velocity: np.ndarray
    turn: np.ndarray
    lag: np.ndarray
    count: np.ndarray


def fit_weights(observed: np.ndarray, last_observed: int | None = None) -> np.ndarray:
    """``[T, N]`` float 0/1 weights of the points a fit uses: every observed step, or only the
    ``last_observed`` most recent observed steps of each track (``observed [T, N]`` bool)."""
    obs = observed.astype(bool)
    if last_observed is None:
        return obs.astype(np.float64)
    from_end = np.cumsum(obs[::-1], axis=0)[::-1]  # [T, N]: observed steps at or after t
    return (obs & (from_end <= last_observed)).astype(np.float64)


def fit_motion(history: np.ndarray, last_observed: int | None = None, turn: bool = False) -> MotionFit:
    """Least-squares constant velocity (and optionally turn rate) of every track.

    Args:
        history: ``[T, N, 2]`` positions, NaN where unobserved.
        last_observed: fit only each track's last this many observed steps (None: all of them).
        turn: also fit a turn rate (a quadratic over the same points, 3+ points needed).
    """
    history = np.asarray(history, dtype=np.float64)
    t_len, n = history.shape[:2]
    obs = np.isfinite(history).all(axis=-1)
    w = fit_weights(obs, last_observed)  # [T, N]
    pts = np.where(w[..., None] > 0, history, 0.0)
    tau = (np.arange(t_len, dtype=np.float64) - (t_len - 1))[:, None]  # [T, 1], 0 at t0
    count = w.sum(axis=0)  # [N]
    safe = np.maximum(count, 1.0)
    t_mean = (w * tau).sum(axis=0) / safe  # [N]
    p_mean = pts.sum(axis=0) / safe[:, None]  # [N, 2]
    dt = (tau - t_mean) * w  # [T, N]
    var = (dt * (tau - t_mean)).sum(axis=0)  # [N]
    cov = (dt[..., None] * (pts - p_mean)).sum(axis=0)  # [N, 2]
    moving = (count >= 2) & (var > 1e-12)
    vel = np.where(moving[:, None], cov / np.where(moving, var, 1.0)[:, None], 0.0)
    pos = p_mean - t_mean[:, None] * vel
    pos[count == 0] = np.nan
    omega = np.zeros(n)
    if turn:
        omega = _turn_rate(pts, w, tau, count)
    return MotionFit(position=pos, velocity=vel, turn=omega, lag=np.where(count > 0, -t_mean, 0.0), count=count.astype(int))


def _turn_rate(pts: np.ndarray, w: np.ndarray, tau: np.ndarray, count: np.ndarray) -> np.ndarray:
    """``[N]`` turn rate from a weighted quadratic fit ``p = a + b tau + c tau^2`` per track."""
    basis = np.concatenate([np.ones_like(tau), tau, tau**2], axis=1)  # [T, 3]
    gram = np.einsum("tn,ti,tj->nij", w, basis, basis)  # [N, 3, 3]
    rhs = np.einsum("tn,ti,tnd->nid", w, basis, pts)  # [N, 3, 2]
    ok = (count >= 3) & (np.abs(np.linalg.det(gram)) > 1e-9)
    omega = np.zeros(len(count))
    if not ok.any():
        return omega
    coef = np.linalg.solve(gram[ok], rhs[ok])  # [n, 3, 2]
    v, acc = coef[:, 1], 2.0 * coef[:, 2]
    speed2 = (v**2).sum(axis=-1)
    cross = v[:, 0] * acc[:, 1] - v[:, 1] * acc[:, 0]
    rate = np.where(speed2 > MIN_TURN_SPEED**2, cross / np.maximum(speed2, 1e-12), 0.0)
    omega[ok] = np.clip(rate, -MAX_TURN, MAX_TURN)
    return omega


def headings(fit: MotionFit, fallback: np.ndarray | None = None, min_speed: float = 1e-3) -> np.ndarray:
    """``[N, 2]`` unit heading of each track: its fitted velocity's direction; for tracks slower than
    ``min_speed`` (metres per step) the direction of ``fallback [N, 2]`` (e.g. the track's position
    relative to the scene origin), and (1, 0) where that is zero too."""
    vel = fit.velocity
    speed = np.linalg.norm(vel, axis=-1)
    out = np.zeros_like(vel)
    out[:, 0] = 1.0
    moving = speed > min_speed
    out[moving] = vel[moving] / speed[moving, None]
    if fallback is not None:
        fb = np.nan_to_num(np.asarray(fallback, dtype=np.float64))
        norm = np.linalg.norm(fb, axis=-1)
        use = ~moving & (norm > 1e-9)
        out[use] = fb[use] / norm[use, None]
    return out


def extrapolate(fit: MotionFit, t_pred: int, angle: float = 0.0, use_turn: bool = False) -> np.ndarray:
    """``[T_pred, N, 2]``: the fitted motion continued from the fitted t0 position, its velocity turned
    by ``angle`` radians (a fan member), and with ``use_turn`` by ``turn * (lag + j)`` at step ``j``."""
    steps = np.arange(1, t_pred + 1, dtype=np.float64)[:, None]  # [T, 1]
    if use_turn:
        phi = angle + fit.turn[None] * (fit.lag[None] + steps)  # [T, N]
    else:
        phi = np.full((t_pred, fit.velocity.shape[0]), angle)
    c, s = np.cos(phi), np.sin(phi)
    v = fit.velocity
    disp = np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=-1)  # [T, N, 2]
    return fit.position[None] + np.cumsum(disp, axis=0)


def fan_paths_torch(
    position: torch.Tensor, velocity: torch.Tensor, angles: torch.Tensor, t_pred: int,
    turn: torch.Tensor | None = None, lag: torch.Tensor | None = None,
) -> torch.Tensor:
    """Torch version of :func:`extrapolate` for K fan angles at once.

    ``position, velocity [R, 2]``, ``angles [K]`` (radians), ``turn, lag [R]`` (None: no turn)
    -> ``[R, T_pred, K, 2]`` positions.
    """
    import torch

    steps = torch.arange(1, t_pred + 1, dtype=position.dtype, device=position.device)  # [T]
    phi = angles[None, None, :].expand(position.shape[0], t_pred, -1)  # [R, T, K]
    if turn is not None:
        phi = phi + (turn[:, None] * (lag[:, None] + steps[None]))[..., None]
    c, s = torch.cos(phi), torch.sin(phi)
    vx, vy = velocity[:, None, None, 0], velocity[:, None, None, 1]
    disp = torch.stack([c * vx - s * vy, s * vx + c * vy], dim=-1)  # [R, T, K, 2]
    return position[:, None, None, :] + torch.cumsum(disp, dim=1)


def into_frame(v: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
    """Vectors ``v [..., 2]`` in the frame whose x axis is the unit ``heading [..., 2]`` (broadcasts)."""
    import torch

    c, s = heading[..., 0], heading[..., 1]
    return torch.stack([c * v[..., 0] + s * v[..., 1], c * v[..., 1] - s * v[..., 0]], dim=-1)


def out_of_frame(v: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`into_frame`: vectors given in the heading's frame, back in the outer frame."""
    import torch

    c, s = heading[..., 0], heading[..., 1]
    return torch.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], dim=-1)


def agent_node_features(
    features: torch.Tensor, observed: torch.Tensor, origin: torch.Tensor, heading: torch.Tensor, scale: float | torch.Tensor
) -> torch.Tensor:
    """Node features ``[B, T, N, 4]`` (scene frame) -> each node's own frame: position relative to
    ``origin [B, N, 2]`` and velocity, both turned into ``heading [B, N, 2]``'s frame and divided by
    ``scale`` (metres, or ``[B, 1, N, 1]`` per node). Unobserved steps (``observed [B, T, N]`` false) are plain zero pads in that frame."""
    import torch

    h = heading[:, None]
    pos = into_frame(features[..., :2] - origin[:, None], h) * observed[..., None].to(features.dtype)
    vel = into_frame(features[..., 2:4], h)
    return torch.cat([pos, vel], dim=-1) / scale
