"""Smoothed histories (``core/smoothing.py``, ``ModelConfig.smooth_history``): jitter out, clean tracks kept."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from stgnit_ros.config import ModelConfig, StgnitConfig
from stgnit_ros.core.model import STGNIT
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.core.smoothing import MIN_NOISE, jitter_sigma, smooth_history

TAU = np.arange(8, dtype=np.float64) - 7.0


def _track(fn) -> np.ndarray:
    """``[8, 1, 2]`` positions ``fn(tau)`` at the steps ``tau = -7 .. 0``."""
    return np.asarray([fn(t) for t in TAU], dtype=np.float64)[:, None]


def test_clean_tracks_are_unchanged() -> None:
    """Tracks without jitter come back as they went in (to ``MIN_NOISE``-ish): a straight walker, a standing person,
    one speeding up and one on a 5 m circle (whose third differences are within the dead band), with gaps."""
    line = _track(lambda t: [2.0 + 0.5 * t, -1.0 + 0.2 * t])
    still = _track(lambda t: [3.0, 4.0])
    faster = _track(lambda t: [0.45 * t + 0.03 * t * t, 0.1 * t])
    circle = _track(lambda t: [5.0 * np.cos(0.096 * t), 5.0 * np.sin(0.096 * t)])
    hist = np.concatenate([line, still, faster, circle], axis=1)
    hist[[1, 4], 0] = np.nan
    hist[2, 2] = np.nan
    out = smooth_history(hist)
    assert np.array_equal(np.isnan(out), np.isnan(hist))
    np.testing.assert_allclose(out[np.isfinite(hist)], hist[np.isfinite(hist)], atol=3 * MIN_NOISE)


def test_jitter_is_estimated_from_anti_correlated_second_differences() -> None:
    """White noise of 5 cm on 300 straight walkers (gaps included): the estimates' root mean square is 5 cm within
    10 %. Tracks without jitter get 0, however they move: straight, speeding up, on a circle, or changing pace at
    random from step to step (a walker's own velocity changes are not anti-correlated)."""
    rng = np.random.default_rng(4)
    truth = rng.uniform(-5, 5, (300, 2))[None] + TAU[:, None, None] * rng.normal(0, 0.4, (300, 2))[None]
    seen = truth + rng.normal(0, 0.05, truth.shape)
    seen[rng.random((8, 300)) < 0.1] = np.nan
    sigma, count = jitter_sigma(seen)
    ok = count >= 2
    assert ok.mean() > 0.5
    assert abs(np.sqrt((sigma[ok] ** 2).mean()) - 0.05) < 0.005
    assert jitter_sigma(truth)[0].max() < 1e-9
    pace = np.cumsum(np.cumsum(rng.normal(0, 0.05, (8, 300, 2)), axis=0) + 0.4, axis=0)  # random accelerations
    assert np.median(jitter_sigma(pace)[0]) < 0.01


def test_jitter_is_taken_out_of_straight_walkers_and_standing_people() -> None:
    """5 cm jitter on 200 straight walkers and 200 standing people (gaps included): the smoothed positions are
    closer to the truth, and the last step's displacement (what two-point constant velocity and the network's
    velocity features read) about half as far off."""
    rng = np.random.default_rng(0)
    n = 400
    vel = np.where(np.arange(n)[:, None] < n // 2, rng.normal(0, 0.4, (n, 2)), 0.0)
    truth = rng.uniform(-5, 5, (n, 2))[None] + TAU[:, None, None] * vel[None]
    seen = truth + rng.normal(0, 0.05, truth.shape)
    seen[:-1][rng.random((7, n)) < 0.15] = np.nan  # t0 always seen
    out = smooth_history(seen)
    ok = np.isfinite(seen[..., 0])
    assert np.array_equal(ok, np.isfinite(out[..., 0]))
    raw_err = np.linalg.norm(seen - truth, axis=-1)[ok].mean()
    err = np.linalg.norm(out - truth, axis=-1)[ok].mean()
    assert err < 0.8 * raw_err
    both = ok[-1] & ok[-2]
    raw_v = np.linalg.norm((seen[-1] - seen[-2]) - vel, axis=-1)[both].mean()
    v = np.linalg.norm((out[-1] - out[-2]) - vel, axis=-1)[both].mean()
    assert v < 0.6 * raw_v


def test_short_tracks_are_followed_and_tracks_do_not_mix() -> None:
    """A track too short for a jitter estimate is followed to within ``MIN_NOISE``; smoothing many tracks at once
    equals smoothing each alone."""
    rng = np.random.default_rng(2)
    steps = rng.normal(0, 0.4, (1, 5, 2)) + rng.normal(0, 0.05, (8, 5, 2))  # walkers changing pace
    hist = rng.uniform(-5, 5, (5, 2)) + steps.cumsum(axis=0) + rng.normal(0, 0.05, (8, 5, 2))
    hist[:4, 0] = np.nan  # four observations: one third difference
    hist[[0, 3, 5], 3] = np.nan
    out = smooth_history(hist)
    np.testing.assert_allclose(out[:, 0], hist[:, 0], atol=3 * MIN_NOISE)
    for i in range(5):
        np.testing.assert_allclose(out[:, i : i + 1], smooth_history(hist[:, i : i + 1]), atol=1e-12, equal_nan=True)


def test_the_predictor_sees_the_smoothed_history() -> None:
    """With ``smooth_history`` the predictor's paths on a jittered scene are those of the same network, without the
    option, on the smoothed scene: the smoothing acts before both passes (and the stop layer's start), nowhere else."""
    rng = np.random.default_rng(3)
    hist = rng.uniform(-3, 3, (1, 6, 2)) + TAU[:, None, None] * rng.normal(0, 0.4, (1, 6, 2))
    hist = hist + rng.normal(0, 0.05, hist.shape)
    hist[2, 1] = np.nan
    torch.manual_seed(0)
    cfg = StgnitConfig(model=ModelConfig(agent_frame=True))
    net = STGNIT(cfg.model).eval()
    plain = TwoPassPredictor(net, cfg)
    smoothed = TwoPassPredictor(net, replace(cfg, model=replace(cfg.model, smooth_history=True)))
    got, want = smoothed.predict(hist), plain.predict(smooth_history(hist))
    np.testing.assert_allclose(got.paths, want.paths, atol=1e-9, equal_nan=True)
    assert smoothed.network_histories([hist])[0] is not hist and plain.network_histories([hist])[0] is hist
    assert np.nanmax(np.abs(plain.predict(hist).paths - got.paths)) > 1e-3
