"""Obstacles that are learnt: the training penalty on predicted points that come within a clearance
of a static obstacle node (``core.model.obstacle_penetration``), and simulated windows as the sensor sees them."""

from __future__ import annotations

import numpy as np
import torch

from stgnit_ros.config import ModelConfig
from stgnit_ros.core.graph import GraphBatch
from stgnit_ros.core.model import STGNIT, obstacle_penetration, stgnit_loss
from stgnit_ros.data.eth_ucy import Recording, windows
from stgnit_ros.learn.training import training_windows
from test.unit.test_network import _batch

ANCHORED_MODEL = ModelConfig(guess_mode=1, velocity_prior=True)


def tiny_batch(paths_future: np.ndarray) -> GraphBatch:
    """One scene, T_pred 2: node 0 a pedestrian starting at (0, 0), nodes 1 and 2 obstacle nodes at (1, 0) and (3, 0).

    ``paths_future [2, 2]``: the pedestrian's ground-truth future."""
    t_obs, n = 8, 3
    feats = torch.zeros(1, t_obs, n, 4)
    feats[0, :, 1, :2] = torch.tensor([1.0, 0.0])
    feats[0, :, 2, :2] = torch.tensor([3.0, 0.0])
    future = torch.zeros(1, 2, n, 2)
    future[0, :, 0] = torch.as_tensor(paths_future, dtype=torch.float32)
    return GraphBatch(
        features=feats, codes=torch.ones(1, t_obs, n, 4), node_mask=torch.ones(1, n, dtype=torch.bool),
        is_obstacle=torch.tensor([[False, True, True]]), predict=torch.tensor([[True, False, False]]),
        last_position=torch.zeros(1, n, 2), last_velocity=torch.zeros(1, n, 2),
        future=future, future_mask=torch.tensor([[True, False, False]]),
    )


def test_penetration_equals_a_hand_computed_case() -> None:
    """Two modes of a pedestrian at (0, 0): mode 0 steps to (1, 0.1) then (2, 0.1); mode 1 to (0, 1), (0, 2).
    Radius 0.25, 2 points a step: mode 0 samples (0.5, 0.05), (1, 0.1), (1.5, 0.1), (2, 0.1): only (1, 0.1) is
    within 0.25 of the obstacle at (1, 0), by 0.25 - 0.1 = 0.15. Mode 1 stays clear. Obstacle rows get nothing."""
    batch = tiny_batch(np.array([[0.0, -1.0], [0.0, -2.0]]))
    paths = torch.zeros(1, 2, 2, 3, 2)
    paths[0, 0, :, 0] = torch.tensor([[1.0, 0.1], [2.0, 0.1]])
    paths[0, 1, :, 0] = torch.tensor([[0.0, 1.0], [0.0, 2.0]])
    got = obstacle_penetration(paths, batch, radius=0.25, substeps=2)
    assert got.shape == (1, 2, 3)
    np.testing.assert_allclose(got[0, :, 0].numpy(), [0.15, 0.0], atol=1e-6)
    assert (got[0, :, 1:] == 0).all()
    # Only the steps themselves (1 point a step): the same here; a step that hops over the obstacle is caught only
    # by the points between the steps.
    hop = torch.zeros(1, 1, 2, 3, 2)
    hop[0, 0, :, 0] = torch.tensor([[2.0, 0.0], [4.0, 0.0]])  # (0,0) -> (2,0) -> (4,0): over both obstacles
    assert float(obstacle_penetration(hop, batch, 0.25, substeps=1)[0, 0, 0]) == 0.0
    np.testing.assert_allclose(float(obstacle_penetration(hop, batch, 0.25, substeps=2)[0, 0, 0]), 0.5, atol=1e-6)
    # A scene without obstacle nodes: zeros.
    no_obst = GraphBatch(**{**batch.__dict__, "is_obstacle": torch.zeros(1, 3, dtype=torch.bool)})
    assert (obstacle_penetration(paths, no_obst, 0.25, 2) == 0).all()


def test_obstacle_term_of_the_loss_pushes_paths_out_and_spares_ground_truth_that_grazes() -> None:
    paths = torch.zeros(1, 3, 2, 3, 2)
    paths[0, :, :, 0] = torch.tensor([[1.0, 0.1], [2.0, 0.1]])  # every mode through the first obstacle's clearance
    logits = torch.zeros(1, 3, 3)
    clear = tiny_batch(np.array([[1.0, -1.0], [2.0, -1.0]]))  # the ground truth keeps its distance
    out = paths.clone().requires_grad_(True)
    loss, parts = stgnit_loss(out, logits, clear, 0.0, obstacle_weight=2.0, obstacle_radius=0.25, obstacle_substeps=2)
    base, _ = stgnit_loss(out, logits, clear, 0.0)
    np.testing.assert_allclose(parts["obstacle"], 0.15, atol=1e-6)  # mean over the 3 modes, 1 scored pedestrian
    np.testing.assert_allclose(float(loss.detach()) - float(base.detach()), 2.0 * 0.15, atol=1e-5)
    (grad,) = torch.autograd.grad(loss - base, out)
    # The term's gradient moves only the point at (1, 0.1), away from the obstacle at (1, 0) along +y:
    # weight 2 x 1/3 (mean over the modes) x d(0.25 - |p - o|)/dy = -2/3 for each mode.
    expected = torch.zeros_like(grad)
    expected[0, :, 0, 0, 1] = -2.0 / 3.0
    torch.testing.assert_close(grad, expected)
    # The same ground truth grazing the obstacle (it passes (1, 0.2)): no term for that pedestrian.
    grazing = tiny_batch(np.array([[1.0, 0.2], [2.0, 0.2]]))
    _, parts = stgnit_loss(paths, logits, grazing, 0.0, obstacle_weight=2.0, obstacle_radius=0.25, obstacle_substeps=2)
    assert parts["obstacle"] == 0.0


def test_obstacle_term_reaches_the_network_on_scenes_with_obstacle_nodes() -> None:
    """On a scene with obstacle nodes the term is positive and its gradient reaches the network's weights; a
    scene without any gets none. (The ground truth is moved far away, so that it keeps the clearance.)"""
    torch.manual_seed(0)
    model = STGNIT(ANCHORED_MODEL)
    batch = _batch(4, gap_prob=0.0)
    assert batch.is_obstacle[0].any() and not batch.is_obstacle[1:].any()
    pred, logits = model(batch)
    far = GraphBatch(**{**batch.__dict__, "future": batch.future + 100.0})
    loss, parts = stgnit_loss(pred, logits, far, 0.5, obstacle_weight=1.0, obstacle_radius=2.0, obstacle_substeps=3)
    off, off_parts = stgnit_loss(pred, logits, far, 0.5)
    assert parts["obstacle"] > 0 and "obstacle" not in off_parts
    pen = obstacle_penetration(pred, far, 2.0, 3)
    assert (pen[0] > 0).any() and (pen[1:] == 0).all()
    grads = torch.autograd.grad(loss - off, [p for p in model.parameters() if p.requires_grad], allow_unused=True)
    assert sum(float(g.abs().sum()) for g in grads if g is not None) > 0


def test_sensor_view_adds_the_simulated_windows_under_p_c() -> None:
    """``train.sim_sensor_view``: a simulated recording contributes its ``p`` windows and its ``p-c`` windows (the
    histories as the sensor sees them), each every ``stride``-th; ETH/UCY recordings only their ``p`` windows."""
    rng = np.random.default_rng(0)
    t, n = 40, 4
    pos = np.cumsum(rng.normal(0.4, 0.05, (t, n, 2)), axis=0)
    removed = rng.random((t, n)) < 0.3
    sim = Recording("sim_columns_1", pos, np.arange(n), 0, removed, None)
    real = Recording("hotel", pos, np.arange(n), 0, removed, None)
    p, pc = windows(sim, "p"), windows(sim, "p-c")
    got = training_windows([sim, real], "p", sim_stride=2, sim_sensor_view=True)
    assert len(got) == len(p[::2]) + len(pc[::2]) + len(windows(real, "p"))
    sensor = [w for w in got if w.recording == "sim_columns_1"][len(p[::2]):]
    assert all(np.array_equal(a.history, b.history, equal_nan=True) for a, b in zip(sensor, pc[::2]))
    assert any(np.isnan(w.history).any() for w in sensor)
    assert len(training_windows([sim, real], "p", sim_stride=2)) == len(p[::2]) + len(windows(real, "p"))
