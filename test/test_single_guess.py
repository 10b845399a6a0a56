"""The single guess (issue 9, top mode): a path trained with the plain ADE next to the best-of-K modes,
scored with them, published first; ``train.heads_only`` trains it (and the scorer) on a frozen network."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stgnit_ros.config import ModelConfig, TrainConfig
from stgnit_ros.core.graph import collate
from stgnit_ros.core.history import prediction_condition
from stgnit_ros.core.model import STGNIT, stgnit_loss
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.ordering import inverse_permutation
from stgnit_ros.core.predictor import prepare_scene, rank_modes
from stgnit_ros.tools.train import load_init_weights
from test.conftest import walking_scene
from test.test_model_v2 import _batch, predictor_for, wall_map

GUESS = ModelConfig(single_guess=True, velocity_prior=True)  # as the shipped models (config/train.yaml)


def test_an_untrained_guess_is_constant_velocity_and_follows_the_modes() -> None:
    """Candidate K is the single guess; its last layer starts at zero, so it is the velocity prior's path."""
    torch.manual_seed(0)
    model = STGNIT(GUESS)
    batch = _batch(5, gap_prob=0.3)
    pred, logits = model(batch)
    k = GUESS.num_modes
    assert model.num_candidates == k + 1 and pred.shape[1] == k + 1 and logits.shape[1] == k + 1
    steps = torch.arange(1, GUESS.t_pred + 1, dtype=pred.dtype)[None, :, None, None]
    cv = batch.last_position[:, None] + steps * batch.last_velocity[:, None]  # [B, T_pred, N, 2]
    real = batch.node_mask & ~batch.is_obstacle
    rows = real[:, None].expand(-1, GUESS.t_pred, -1)
    torch.testing.assert_close(pred[:, k][rows], cv[rows])
    # Without the velocity prior an untrained guess stands still.
    still = STGNIT(ModelConfig(single_guess=True))(batch)[0][:, k]
    torch.testing.assert_close(still[rows], batch.last_position[:, None].expand(-1, GUESS.t_pred, -1, -1)[rows])
    # The modes are those of the same network without the guess (the head only reads them).
    plain = STGNIT(ModelConfig(velocity_prior=True))
    missing = load_init_weights(plain, {n: v for n, v in model.state_dict().items() if not n.startswith("GuessHead.")})
    assert missing == []
    torch.testing.assert_close(plain(batch)[0], pred[:, :k])


def test_loss_trains_the_guess_on_every_sample_and_the_modes_best_of_k() -> None:
    """Best-of-K over the K modes only, + weight x the guess's own ADE, and the cross-entropy's target is the
    best of all K + 1 candidates: checked against the plain computation on a tiny batch."""
    torch.manual_seed(2)
    model = STGNIT(GUESS)
    batch = _batch(7, gap_prob=0.2)
    pred, logits = model(batch)
    loss, parts = stgnit_loss(pred, logits, batch, 0.5, guess_weight=2.0)
    err = torch.linalg.norm(pred - batch.future.unsqueeze(1), dim=-1).mean(dim=2)  # [B, K+1, N]
    mask = batch.future_mask
    best_of_k = err[:, :-1].min(dim=1).values[mask].mean()
    guess = err[:, -1][mask].mean()
    ce = torch.nn.functional.cross_entropy(logits.permute(0, 2, 1)[mask], err.argmin(dim=1)[mask]).detach()
    best_of_k = best_of_k.detach()
    assert abs(parts["ade"] - float(best_of_k)) < 1e-6 and abs(parts["guess_ade"] - float(guess.detach())) < 1e-6
    assert abs(parts["ce"] - float(ce)) < 1e-6
    assert abs(float(loss.detach()) - float(best_of_k + 0.5 * ce + 2.0 * guess.detach())) < 1e-5
    # The guess's term reaches the head (its zero-initialised last layer first); the head's input modes are
    # detached, so it does not reach the modes' MLP.
    model.zero_grad()
    (2.0 * guess).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.GuessHead.net[-1].parameters())
    assert all(p.grad is None or p.grad.abs().max() == 0 for p in model.MLP[4].parameters())


def test_rank_modes_leads_with_the_guess_keeps_k_and_renormalises() -> None:
    k1, t, n = 4, 12, 3
    paths = np.arange(k1 * t * n * 2, dtype=float).reshape(k1, t, n, 2)
    probs = np.array([[0.1, 0.5, np.nan], [0.4, 0.1, np.nan], [0.2, 0.3, np.nan], [0.3, 0.1, np.nan]])  # row 3 = the guess
    got, p = rank_modes(paths, probs, keep=3, lead=3)
    order = {0: [3, 1, 2], 1: [3, 0, 2], 2: [3, 0, 1]}  # the guess first, then by probability; NaN track keeps its order
    for track, modes in order.items():
        np.testing.assert_array_equal(got[:, :, track], paths[modes, :, track])
    np.testing.assert_allclose(p[:, 0], np.array([0.3, 0.4, 0.2]) / 0.9)
    np.testing.assert_allclose(p[:, 1], np.array([0.1, 0.5, 0.3]) / 0.9)
    assert np.isnan(p[:, 2]).all()
    # Without a lead: the 3 most probable of the 4.
    got, p = rank_modes(paths, probs, keep=3)
    np.testing.assert_array_equal(got[:, :, 0], paths[[1, 3, 2], :, 0])
    np.testing.assert_allclose(p.sum(axis=0)[:2], 1.0)


@pytest.mark.parametrize("lead_with_guess", [True, False])
def test_predictor_publishes_k_paths_with_the_guess_first(lead_with_guess: bool) -> None:
    cfg = ModelConfig(single_guess=True, velocity_prior=True, lead_with_guess=lead_with_guess)
    predictor = predictor_for(cfg, seed=4)
    with torch.no_grad():  # a trained-looking head: the guess no longer equals constant velocity
        for p in predictor.model.GuessHead.parameters():
            p.add_(0.05 * torch.randn_like(p))
    hist, _ = walking_scene(8, seed=9, gap_prob=0.3)
    pred = predictor.predict(hist)
    ok = pred.predicted
    assert pred.paths.shape[0] == cfg.num_modes == pred.probabilities.shape[0]
    np.testing.assert_allclose(pred.probabilities[:, ok].sum(axis=0), 1.0, atol=1e-6)
    scene, order = prepare_scene(hist, ok, predictor.config.ordering)
    with torch.no_grad():
        out, logits = predictor.model(collate([scene]))
    inv = inverse_permutation(order)
    raw = out[0].numpy()[:, :, inv] + scene.origin  # [K+1, T, N, 2]
    raw_p = torch.softmax(logits[0], dim=0).numpy()[:, inv]
    for track in np.flatnonzero(ok):
        if lead_with_guess:
            rest = np.argsort(-raw_p[:3, track], kind="stable")[:2]
            modes = [3, *rest]
        else:
            modes = list(np.argsort(-raw_p[:, track], kind="stable")[:3])
        np.testing.assert_allclose(pred.paths[:, :, track], raw[modes, :, track], atol=1e-5)
        np.testing.assert_allclose(pred.probabilities[:, track], raw_p[modes, track] / raw_p[modes, track].sum(), atol=1e-5)
    if lead_with_guess:
        assert (np.diff(pred.probabilities[1:, ok], axis=0) <= 0).all()
    else:
        assert (np.diff(pred.probabilities[:, ok], axis=0) <= 0).all()


def test_obstacle_nodes_come_from_the_modes_not_the_guess() -> None:
    """Pass 2's obstacle nodes are chosen from the K modes of pass 1, as in training (data/samples.py)."""
    predictor = predictor_for(GUESS, seed=1)
    with torch.no_grad():  # a guess far off the modes: were it used, it would pick other cells
        predictor.model.GuessHead.net[-1].bias.copy_(torch.tensor([0.0, 1.0]))
    hist, _ = walking_scene(6, seed=3)
    nodes = ObstacleNodes(wall_map(), predictor.config.obstacles)
    pred = predictor.predict(hist, nodes)
    first = predictor.predict(hist, nodes, use_obstacles=False)
    modes_only = first.paths if not predictor.lead else None
    scene, order = prepare_scene(hist, prediction_condition(hist), predictor.config.ordering)
    with torch.no_grad():
        out, _ = predictor.model(collate([scene]))
    raw = out[0, : GUESS.num_modes].numpy()[:, :, inverse_permutation(order)] + scene.origin
    want = nodes.select(raw[:, :, pred.predicted].reshape(-1, 2))
    assert modes_only is None and len(want) > 0
    np.testing.assert_allclose(pred.obstacles, want)


def test_init_keeps_fresh_heads_only_where_the_checkpoint_lacks_them() -> None:
    plain = STGNIT(ModelConfig()).state_dict()
    model = STGNIT(GUESS)
    fresh = load_init_weights(model, plain)
    assert fresh and all(name.startswith("GuessHead.") for name in fresh)
    with pytest.raises(RuntimeError, match="does not match"):
        load_init_weights(model, {n: v for n, v in plain.items() if not n.startswith("MLP.")})


def test_heads_only_training_changes_only_the_heads(tmp_path, data_root) -> None:
    """``train.heads_only``: after training, every weight but the mode scorer's and the guess's is as loaded."""
    from stgnit_ros.config import StgnitConfig
    from stgnit_ros.core.predictor import save_checkpoint
    from stgnit_ros.tools.train import train

    torch.manual_seed(0)
    start = STGNIT(ModelConfig())
    init = tmp_path / "init.pt"
    save_checkpoint(init, start, StgnitConfig())
    tcfg = TrainConfig(epochs=2, max_steps_per_epoch=3, batch_size=4, threads=1, heads_only=True)
    summary = train(StgnitConfig(model=GUESS), tcfg, "hotel", tmp_path / "run", data_root, progress=False, init=init)
    assert summary["init"]["fresh"]
    got = torch.load(tmp_path / "run" / "last.pt", weights_only=False)["state_dict"]
    before = start.state_dict()
    heads = ("ModeScorer.", "GuessHead.")
    for name, value in got.items():
        if name.startswith(heads):
            continue
        torch.testing.assert_close(value, before[name], rtol=0, atol=0, msg=name)
    assert any(not torch.equal(got[n], before[n]) for n in before if n.startswith("ModeScorer."))
    assert any(float(got[n].abs().sum()) > 0 for n in got if n.startswith("GuessHead.net.4"))


# --- the anchored form: one of the K modes is the single guess -------------------------------------------------------------------

ANCHORED = ModelConfig(guess_mode=1, velocity_prior=True)


def test_anchored_guess_loss_keeps_best_of_k_over_every_mode() -> None:
    """With ``guess_mode``: best-of-K and the cross-entropy's target run over all K modes (the guess included),
    plus weight x the guess mode's own ADE; no extra path."""
    torch.manual_seed(3)
    model = STGNIT(ANCHORED)
    batch = _batch(8, gap_prob=0.2)
    pred, logits = model(batch)
    assert model.num_candidates == 3 and pred.shape[1] == 3 and model.guess_index == 1
    loss, parts = stgnit_loss(pred, logits, batch, 0.5, guess_weight=1.5, guess_mode=1)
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


def test_predictor_publishes_the_anchored_guess_first_and_the_rest_by_probability() -> None:
    predictor = predictor_for(ANCHORED, seed=5)
    assert predictor.lead == 1
    hist, _ = walking_scene(7, seed=11, gap_prob=0.3)
    pred = predictor.predict(hist)
    ok = pred.predicted
    scene, order = prepare_scene(hist, ok, predictor.config.ordering)
    with torch.no_grad():
        out, logits = predictor.model(collate([scene]))
    inv = inverse_permutation(order)
    raw = out[0].numpy()[:, :, inv] + scene.origin
    raw_p = torch.softmax(logits[0], dim=0).numpy()[:, inv]
    for track in np.flatnonzero(ok):
        rest = [m for m in np.argsort(-raw_p[:, track], kind="stable") if m != 1]
        np.testing.assert_allclose(pred.paths[:, :, track], raw[[1, *rest], :, track], atol=1e-5)
        np.testing.assert_allclose(pred.probabilities[:, track], raw_p[[1, *rest], track], atol=1e-6)
    np.testing.assert_allclose(pred.probabilities[:, ok].sum(axis=0), 1.0, atol=1e-6)
    assert (np.diff(pred.probabilities[1:, ok], axis=0) <= 0).all()
