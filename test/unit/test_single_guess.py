"""The single guess (top mode): one of the K modes (``guess_mode``) also trained with its own ADE on
every pedestrian, published first, the other modes after it by probability."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stgnit_ros.config import ModelConfig
from stgnit_ros.core.graph import collate
from stgnit_ros.core.history import prediction_condition
from stgnit_ros.core.model import STGNIT, stgnit_loss
from stgnit_ros.core.ordering import inverse_permutation
from stgnit_ros.core.predictor import TwoPassPredictor, prepare_scene, rank_modes
from test.conftest import walking_scene, with_onnx
from test.unit.test_network import _batch, predictor_for, service_ticks


def raw_outputs(predictor, hist: np.ndarray, predict: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The network's own outputs on one scene, in input order, before any ranking: ``[K, T, N, 2]`` world
    paths and ``[K, N]`` probabilities (first pass)."""
    scene, order = prepare_scene(hist, predict, predictor.config.ordering)
    with torch.no_grad():
        out, logits = predictor.model(collate([scene]))
    inv = inverse_permutation(order)
    return out[0].numpy()[:, :, inv] + scene.origin, torch.softmax(logits[0], dim=0).numpy()[:, inv]


def test_rank_modes_leads_with_the_guess_and_sorts_the_rest() -> None:
    k, t, n = 3, 12, 3
    paths = np.arange(k * t * n * 2, dtype=float).reshape(k, t, n, 2)
    probs = np.array([[0.5, 0.2, np.nan], [0.1, 0.5, np.nan], [0.4, 0.3, np.nan]])  # mode 1 = the guess
    got, p = rank_modes(paths, probs, lead=1)
    order = {0: [1, 0, 2], 1: [1, 2, 0], 2: [1, 0, 2]}  # the guess first, then by probability; NaN track: the lead, then model order
    for track, modes in order.items():
        np.testing.assert_array_equal(got[:, :, track], paths[modes, :, track])
        np.testing.assert_array_equal(p[:, track], probs[modes, track])


def test_guess_mode_must_be_one_of_the_modes() -> None:
    with pytest.raises(ValueError, match="guess_mode"):
        STGNIT(ModelConfig(guess_mode=3))


# --- loss and predictor -------------------------------------------------------------------------------------------------------------------

ANCHORED = ModelConfig(guess_mode=1, velocity_prior=True)


def test_anchored_guess_loss_keeps_best_of_k_over_every_mode() -> None:
    """With ``guess_mode``: best-of-K and the cross-entropy's target run over all K modes (the guess included),
    plus weight x the guess mode's own ADE; no extra path."""
    torch.manual_seed(3)
    model = STGNIT(ANCHORED)
    batch = _batch(8, gap_prob=0.2)
    pred, logits = model(batch)
    assert pred.shape[1] == 3
    loss, parts = stgnit_loss(pred, logits, batch, 0.5, guess_mode=1, guess_weight=1.5)
    err = torch.linalg.norm(pred - batch.future.unsqueeze(1), dim=-1).mean(dim=2).detach()  # [B, K, N]
    mask = batch.future_mask
    best_of_k = err.min(dim=1).values[mask].mean()
    guess = err[:, 1][mask].mean()
    ce = torch.nn.functional.cross_entropy(logits.detach().permute(0, 2, 1)[mask], err.argmin(dim=1)[mask])
    assert abs(parts["ade"] - float(best_of_k)) < 1e-6 and abs(parts["guess_ade"] - float(guess)) < 1e-6
    assert abs(parts["ce"] - float(ce)) < 1e-6
    assert abs(float(loss.detach()) - float(best_of_k + 0.5 * ce + 1.5 * guess)) < 1e-5
    plain, plain_parts = stgnit_loss(pred, logits, batch, 0.5)
    assert "guess_ade" not in plain_parts and abs(float(plain.detach()) - float(best_of_k + 0.5 * ce)) < 1e-5
    # The guess's own term reaches the guess mode at every scored pedestrian (best of K or not), and no other mode.
    out = pred.detach().requires_grad_(True)
    term = stgnit_loss(out, logits.detach(), batch, 0.0, guess_mode=1)[0] - stgnit_loss(out, logits.detach(), batch, 0.0)[0]
    (grad,) = torch.autograd.grad(term, out)
    per_node = grad.abs().sum(dim=(2, 4))  # [B, K, N]
    assert (per_node[:, 1][mask] > 0).all() and (per_node[:, 1][mask] > 0).sum() > (err.argmin(dim=1)[mask] == 1).sum()
    assert (per_node[:, [0, 2]] == 0).all() and (per_node[:, 1][~mask] == 0).all()


def test_predictor_publishes_the_anchored_guess_first_and_the_rest_by_probability() -> None:
    predictor = predictor_for(ANCHORED, seed=5)
    assert predictor.lead == 1
    hist, _ = walking_scene(7, seed=11, gap_prob=0.3)
    pred = predictor.predict(hist)
    ok = pred.predicted
    raw, raw_p = raw_outputs(predictor, hist, ok)
    for track in np.flatnonzero(ok):
        rest = [m for m in np.argsort(-raw_p[:, track], kind="stable") if m != 1]
        np.testing.assert_allclose(pred.paths[:, :, track], raw[[1, *rest], :, track], atol=1e-5)
        np.testing.assert_allclose(pred.probabilities[:, track], raw_p[[1, *rest], track], atol=1e-6)
    np.testing.assert_allclose(pred.probabilities[:, ok].sum(axis=0), 1.0, atol=1e-6)
    assert (np.diff(pred.probabilities[1:, ok], axis=0) <= 0).all()


def test_one_mode_at_the_service_is_the_single_guess(tmp_path) -> None:
    """A checkpoint with ``guess_mode``: ``num_modes: 1`` publishes the guess (not the most probable mode),
    ``num_modes: 3`` the guess first, and the tick says so (``guess_first``)."""
    from stgnit_ros.config import StgnitConfig
    from stgnit_ros.core.predictor import save_checkpoint

    torch.manual_seed(7)
    path = tmp_path / "guess.pt"
    save_checkpoint(path, STGNIT(ANCHORED), StgnitConfig(model=ANCHORED))
    results = service_ticks(with_onnx(path))  # the service runs the node's default backend (ONNX Runtime)
    (_, one), (_, three) = results[1], results[3]
    assert one.guess_first and three.guess_first and three.ranked
    np.testing.assert_allclose(one.paths[0], three.paths[0], atol=1e-6)
    # The network's own outputs on the same window: mode 0 published is raw mode 1 (the guess), whatever its probability.
    ok = prediction_condition(three.history)
    torch_pred = TwoPassPredictor.load(path)  # the torch module of the same checkpoint, with the service's edge limits
    torch_pred.config = results[3][0].predictor.config
    torch_pred.model.config = torch_pred.config.model
    seen = torch_pred.network_histories([three.history])[0]  # as the network saw it (the node smooths histories)
    raw, raw_p = raw_outputs(torch_pred, seen, ok)
    assert (np.argmax(raw_p[:, ok], axis=0) != 1).any()  # somewhere the guess is not the most probable: still first
    np.testing.assert_allclose(one.paths[0], raw[1][:, ok], atol=1e-5)
    np.testing.assert_allclose(one.probabilities[0], raw_p[1, ok], atol=1e-6)
