"""Training samples draw their extra gaps and jitter from (seed, epoch, window index): the same whichever process of a
data-parallel run builds a window, and in whatever order (what keeps two ranks in step with one process)."""

from __future__ import annotations

import numpy as np

from stgnit_ros.config import ObstacleConfig, OrderingConfig
from stgnit_ros.core.history import observed_mask, prediction_condition
from stgnit_ros.data.eth_ucy import Window
from stgnit_ros.data.samples import TrainingSamples
from test.conftest import walking_scene


def windows(count: int = 6) -> list[Window]:
    out = []
    for s in range(count):
        hist, fut = walking_scene(5, seed=s)
        predict = prediction_condition(hist)
        out.append(Window(hist, fut, predict, predict & observed_mask(fut).all(axis=0), np.arange(5), s, "synthetic", None))
    return out


def histories(samples: TrainingSamples, order: list[int]) -> dict[int, np.ndarray]:
    return {i: samples.inputs(i)[1] for i in order}


def test_draws_do_not_depend_on_the_order_or_the_process() -> None:
    """Catches draws from one sequential generator (two ranks, each building its share, would then see other gaps
    than one process building the whole batch) and draws that ignore the epoch (the same gaps every epoch)."""
    ws = windows()
    one = TrainingSamples(ws, OrderingConfig(), ObstacleConfig(), gap_prob=0.3, seed=3, jitter=0.05)
    rank0 = TrainingSamples(ws, OrderingConfig(), ObstacleConfig(), gap_prob=0.3, seed=3, jitter=0.05)
    rank1 = TrainingSamples(ws, OrderingConfig(), ObstacleConfig(), gap_prob=0.3, seed=3, jitter=0.05)
    whole = histories(one, list(range(6)))
    shares = {**histories(rank1, [5, 3, 1]), **histories(rank0, [4, 2, 0])}
    for i in range(6):
        np.testing.assert_array_equal(shares[i], whole[i])
    assert any(np.isnan(h).sum() > np.isnan(w.history).sum() for h, w in zip(whole.values(), ws))  # gaps were drawn
    one.set_epoch(1)
    again = histories(one, list(range(6)))
    assert not any(np.array_equal(again[i], whole[i], equal_nan=True) for i in range(6))  # a new epoch, new draws


def test_smoothing_acts_after_the_gaps_and_jitter() -> None:
    """With ``smoothing`` (a model trained with ``smooth_history``), each training history is the smoothed one of the
    same gapped and jittered draw, as the predictor smooths at run time: catches training and inference seeing
    different inputs."""
    from stgnit_ros.core.smoothing import smooth_history

    ws = windows()
    raw = TrainingSamples(ws, OrderingConfig(), ObstacleConfig(), gap_prob=0.3, seed=3, jitter=0.05)
    smoothed = TrainingSamples(ws, OrderingConfig(), ObstacleConfig(), gap_prob=0.3, seed=3, jitter=0.05,
                               smoothing=(0.03, 0.0))
    for i in range(6):
        want = smooth_history(raw.inputs(i)[1], 0.03, 0.0)
        np.testing.assert_allclose(smoothed.inputs(i)[1], want, atol=1e-12, equal_nan=True)
    assert any(np.nanmax(np.abs(smoothed.inputs(i)[1] - raw.inputs(i)[1])) > 1e-3 for i in range(6))
