"""STGN-IT: compensation and channelled adjacency against hand-computed tiny cases, the node
order, ranked modes, the ablation switches, gradients to every module, and training through the graph."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from stgnit_ros.config import ModelConfig, ObstacleConfig, OrderingConfig, StgnitConfig
from stgnit_ros.core.graph import GraphBatch, collate
from stgnit_ros.core.history import prediction_condition
from stgnit_ros.core.model import STGNIT, ChannelledSTGCN, StateReadoutGRU, neighbours_from_pairs, stgnit_loss
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.ordering import dbscan_order, inverse_permutation
from stgnit_ros.core.predictor import TwoPassPredictor, prepare_scene, rank_modes, scene_order
from test.conftest import walking_scene

# --- hand-computed tiny cases --------------------------------------------------------------------------------------------------


def _sigmoid(v: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-v))


def _gru_steps(x: np.ndarray, w_ih: np.ndarray, w_hh: np.ndarray, b_ih: np.ndarray, b_hh: np.ndarray) -> np.ndarray:
    """Hidden states ``[T, H]`` of one GRU direction over ``x [T, C]`` from h = 0 (gates r, z, n in that order)."""
    hd = w_hh.shape[1]
    h = np.zeros(hd)
    out = []
    for xt in x:
        gi, gh = w_ih @ xt + b_ih, w_hh @ h + b_hh
        r = _sigmoid(gi[:hd] + gh[:hd])
        z = _sigmoid(gi[hd : 2 * hd] + gh[hd : 2 * hd])
        n = np.tanh(gi[2 * hd :] + r * gh[2 * hd :])
        h = (1.0 - z) * n + z * h
        out.append(h)
    return np.stack(out)


# Hand-chosen weights (C = 2 inputs, H = 2 hidden): gates r, z, n stacked as torch.nn.GRU stores them.
W_IH = np.array([[0.5, -0.3], [0.2, 0.4], [-0.6, 0.1], [0.3, 0.3], [0.7, -0.2], [-0.1, 0.8]])
W_HH = np.array([[0.1, 0.2], [-0.3, 0.5], [0.4, -0.2], [0.2, 0.1], [-0.5, 0.3], [0.6, 0.4]])
B_IH = np.array([0.1, -0.1, 0.05, 0.2, -0.2, 0.3])
B_HH = np.array([-0.05, 0.1, 0.2, -0.1, 0.15, -0.25])
W_FILL = np.array([[1.5, -0.5], [0.25, 2.0]])  # phi_c for one direction
B_FILL = np.array([0.3, -0.7])


def _set(param: torch.nn.Parameter, value: np.ndarray) -> None:
    with torch.no_grad():
        param.copy_(torch.as_tensor(np.ascontiguousarray(value), dtype=param.dtype))


@pytest.mark.parametrize("bidirectional", [False, True])
def test_compensation_gru_equals_hand_computed_equations(bidirectional: bool) -> None:
    """Equations GRU_HDV / FC_HDV: H = GRU(X) over every step, X_c = phi_c(H) at every step (observed ones too)."""
    comp = StateReadoutGRU(2, 2, bidirectional=bidirectional)
    gru = comp.gru
    _set(gru.weight_ih_l0, W_IH)
    _set(gru.weight_hh_l0, W_HH)
    _set(gru.bias_ih_l0, B_IH)
    _set(gru.bias_hh_l0, B_HH)
    if bidirectional:  # the reverse direction: other (hand-chosen) weights
        _set(gru.weight_ih_l0_reverse, W_IH[::-1] * 0.8)
        _set(gru.weight_hh_l0_reverse, -W_HH)
        _set(gru.bias_ih_l0_reverse, B_IH[::-1])
        _set(gru.bias_hh_l0_reverse, B_HH * 2.0)
        w_fill = np.concatenate([W_FILL, np.array([[0.4, -1.0], [0.9, 0.2]])], axis=1)  # [C, 2H]
    else:
        w_fill = W_FILL
    _set(comp.fill.weight, w_fill)
    _set(comp.fill.bias, B_FILL)

    x = np.array([[0.8, -1.2], [0.3, 0.6]])  # R = 1 row, T = 2 steps, C = 2
    observed = torch.ones(1, 2)  # both steps observed: still phi_c of the hidden state, never the input
    h = _gru_steps(x, W_IH, W_HH, B_IH, B_HH)  # [T, H]
    if bidirectional:
        back = _gru_steps(x[::-1], W_IH[::-1] * 0.8, -W_HH, B_IH[::-1], B_HH * 2.0)[::-1]  # step t: reverse GRU's state at t
        h = np.concatenate([h, back], axis=1)
    want = h @ w_fill.T + B_FILL  # [T, C]

    out, last = comp(torch.as_tensor(x, dtype=torch.float32)[None], observed)
    np.testing.assert_allclose(out[0].detach().numpy(), want, atol=1e-6)
    np.testing.assert_allclose(last[0].detach().numpy(), h[-1], atol=1e-6)
    assert not np.allclose(out[0].detach().numpy(), x, atol=1e-2)  # observed steps are not passed through
    # ``observed`` takes no part: the codes are in the embedding already.
    out0, _ = comp(torch.as_tensor(x, dtype=torch.float32)[None], torch.zeros(1, 2))
    torch.testing.assert_close(out0, out)
    with torch.no_grad():  # inference computes the same
        torch.testing.assert_close(comp(torch.as_tensor(x, dtype=torch.float32)[None], observed)[0], out.detach())


# ST-GCN tiny case: 3 nodes, 1 step, 2 channels.
X_NODES = np.array([[1.0, -0.5], [0.2, 0.7], [-1.1, 0.4]])  # Vfc[t=0, j]
PAIRS = [(0, 1), (0, 2), (1, 0), (2, 0), (2, 1)]  # (i receives from j); node 1 hears node 0 only
AFC = np.array([[0.5, -1.0], [2.0, 0.3], [-0.4, 0.9], [1.2, 1.2], [0.0, -2.5]])  # Afc[t=0, i, j, :] per pair
W_N = np.array([[0.6, -0.2], [0.3, 1.1]])
W_E = np.array([[-0.7, 0.5], [0.2, 0.4]])


def _hand_messages(edge_message: bool) -> np.ndarray:
    """``[N, C]``: per receiving node i and channel c, softmax over its neighbours' Afc[i, j, c] and a self
    loop of logit 0 (the self loop sends nothing), times ``W_n x_j (+ W_e Afc_ij)``."""
    msg = np.zeros((3, 2))
    for i in range(3):
        nbrs = [(p, j) for p, (ii, j) in enumerate(PAIRS) if ii == i]
        for c in range(2):
            logits = np.array([AFC[p, c] for p, _ in nbrs] + [0.0])
            a = np.exp(logits) / np.exp(logits).sum()
            for (p, j), a_ij in zip(nbrs, a[:-1]):
                sent = W_N @ X_NODES[j] + (W_E @ AFC[p] if edge_message else 0.0)
                msg[i, c] += a_ij * sent[c]
    return msg


def _dense_messages(edge_message: bool) -> np.ndarray:
    """The same with the dense channelled adjacency ``[T, N, N, C]`` built by hand."""
    logits = np.full((1, 3, 3, 2), -np.inf)
    afc = np.zeros((1, 3, 3, 2))
    for p, (i, j) in enumerate(PAIRS):
        logits[0, i, j] = AFC[p]
        afc[0, i, j] = AFC[p]
    for i in range(3):
        logits[0, i, i] = 0.0  # self loop
    a = np.exp(logits) / np.exp(logits).sum(axis=2, keepdims=True)
    a[:, np.arange(3), np.arange(3)] = 0.0  # the self term has its own weights
    sent = np.einsum("cd,tjd->tjc", W_N, X_NODES[None])[:, None] + (np.einsum("cd,tijd->tijc", W_E, afc) if edge_message else 0.0)
    return (a * sent).sum(axis=2)[0]


@pytest.mark.parametrize("edge_message", [True, False])
def test_channelled_stgcn_messages_equal_hand_computed_and_dense(edge_message: bool) -> None:
    gcn = ChannelledSTGCN(2, 7, edge_message=edge_message)
    _set(gcn.nb_w.weight, W_N)
    if edge_message:
        _set(gcn.edge_w.weight, W_E)
    x = torch.as_tensor(X_NODES, dtype=torch.float32)[None, None]  # [B=1, T=1, N=3, C=2]
    pairs = torch.tensor([(0, i, j) for i, j in PAIRS])
    edges = torch.as_tensor(AFC, dtype=torch.float32)[:, None]  # [P, T=1, C]
    got = gcn.messages(x, edges, neighbours_from_pairs(pairs, 1, 3))[0, 0].detach().numpy()
    hand = _hand_messages(edge_message)
    np.testing.assert_allclose(got, hand, atol=1e-6)
    np.testing.assert_allclose(_dense_messages(edge_message), hand, atol=1e-12)
    # Any pair order, and the scene as the second of a batch: the same messages.
    perm = torch.tensor([3, 0, 4, 2, 1])
    x2 = torch.cat([torch.zeros_like(x), x])
    pairs2 = pairs[perm].clone()
    pairs2[:, 0] = 1
    got2 = gcn.messages(x2, edges[perm], neighbours_from_pairs(pairs2, 2, 3))
    np.testing.assert_allclose(got2[1, 0].detach().numpy(), hand, atol=1e-6)
    assert (got2[0] == 0).all()  # a scene without edges gets no message


# --- scenes and predictors ------------------------------------------------------------------------------------------------------


def wall_map() -> OccupancyMap:
    """A wall along x = 3 m (y in [-6, 6]) and 0.3 m pillars every 2 m."""
    occ = np.zeros((160, 160), dtype=bool)  # 0.1 m cells, origin (-8, -8)
    occ[20:140, 110:113] = True
    for r in range(5, 160, 20):
        for c in range(5, 160, 20):
            occ[r : r + 3, c : c + 3] = True
    return OccupancyMap(occ, 0.1, np.array([-8.0, -8.0]), "map")


def predictor_for(model_cfg: ModelConfig, seed: int = 0, **config) -> TwoPassPredictor:
    torch.manual_seed(seed)
    return TwoPassPredictor(STGNIT(model_cfg), StgnitConfig(model=model_cfg, **config))


def _batch(seed: int, gap_prob: float = 0.3, n_scenes: int = 3, obstacles: bool = True) -> GraphBatch:
    scenes = []
    for s in range(n_scenes):
        hist, fut = walking_scene(4 + s, seed=seed + s, gap_prob=gap_prob)
        obst = np.array([[0.0, 1.0], [2.0, -1.5]]) if obstacles and s == 0 else None
        scenes.append(prepare_scene(hist, prediction_condition(hist), OrderingConfig(), obst, fut)[0])
    return collate(scenes)


@pytest.mark.parametrize("with_map", [False, True])
def test_outputs_do_not_depend_on_the_input_order(with_map: bool) -> None:
    """Permute the tracks, un-permute the outputs: the same paths and probabilities (DBSCAN on, two passes)."""
    predictor = predictor_for(ModelConfig())
    assert predictor.config.ordering.enabled
    hist, _ = walking_scene(14, seed=4, gap_prob=0.3)
    hist[:-1, 3] = np.nan  # seen at t0 only: a neighbour, not predicted
    nodes = ObstacleNodes(wall_map(), predictor.config.obstacles) if with_map else None
    want = predictor.predict(hist, nodes)
    if with_map:
        assert len(want.obstacles) > 0
    for seed in range(3):
        perm = np.random.default_rng(seed).permutation(hist.shape[1])
        inv = inverse_permutation(perm)
        got = predictor.predict(hist[:, perm], nodes)
        np.testing.assert_array_equal(got.predicted[inv], want.predicted)
        np.testing.assert_allclose(got.paths[:, :, inv], want.paths, atol=1e-5, rtol=0, equal_nan=True)
        np.testing.assert_allclose(got.probabilities[:, inv], want.probabilities, atol=1e-5, rtol=0, equal_nan=True)
        np.testing.assert_allclose(got.obstacles, want.obstacles)


# --- ranked modes ---------------------------------------------------------------------------------------------------------------


def test_rank_modes_sorts_each_track_and_moves_its_paths_along() -> None:
    k, t, n = 3, 12, 4
    paths = np.arange(k * t * n * 2, dtype=float).reshape(k, t, n, 2)
    probs = np.array([[0.2, 0.5, np.nan, 0.4], [0.7, 0.3, np.nan, 0.4], [0.1, 0.2, np.nan, 0.2]])
    got_paths, got_probs = rank_modes(paths, probs)
    order = {0: [1, 0, 2], 1: [0, 1, 2], 2: [0, 1, 2], 3: [0, 1, 2]}  # track 2 (NaN) keeps its order; a tie keeps the model's
    for track, modes in order.items():
        np.testing.assert_array_equal(got_paths[:, :, track], paths[modes, :, track])
        np.testing.assert_array_equal(got_probs[:, track], probs[modes, track])


def test_mode_probabilities_sum_to_one_are_sorted_and_rank_the_paths() -> None:
    predictor = predictor_for(ModelConfig(), seed=3)
    assert predictor.ranked
    hist, _ = walking_scene(9, seed=6, gap_prob=0.3)
    hist[:-1, 2] = np.nan  # not predicted
    pred = predictor.predict(hist)
    p, ok = pred.probabilities, pred.predicted
    assert ok.sum() >= 5 and not ok[2]
    np.testing.assert_allclose(p[:, ok].sum(axis=0), 1.0, atol=1e-6)
    assert (np.diff(p[:, ok], axis=0) <= 0).all()  # most likely first
    assert np.isnan(p[:, ~ok]).all() and np.isnan(pred.paths[:, :, ~ok]).all()
    assert not np.allclose(p[:, ok], 1.0 / 3.0, atol=1e-3)  # learned scores, not uniform

    # The plain computation (unranked modes): each path moved with its probability.
    scene, order = prepare_scene(hist, ok, predictor.config.ordering)
    with torch.no_grad():
        out, logits = predictor.model(collate([scene]))
    inv = inverse_permutation(order)
    raw = out[0].numpy()[:, :, inv] + scene.origin
    raw_p = torch.softmax(logits[0], dim=0).numpy()[:, inv]
    for track in np.flatnonzero(ok):
        modes = np.argsort(-raw_p[:, track], kind="stable")
        np.testing.assert_allclose(pred.paths[:, :, track], raw[modes, :, track], atol=1e-5)
        np.testing.assert_allclose(p[:, track], raw_p[modes, track], atol=1e-6)

    unranked = predictor_for(ModelConfig(mode_head=False))
    assert not unranked.ranked
    q = unranked.predict(hist).probabilities
    np.testing.assert_allclose(q[:, ok], 1.0 / 3.0, atol=1e-7)


def service_ticks(checkpoint, ks: tuple[int, ...] = (1, 3)) -> dict:
    """``{k: (service, tick)}``: a service on ``checkpoint`` publishing ``k`` modes, fed 6 walkers for 8 steps, ticked once."""
    from stgnit_ros.core.service import PredictionService, ServiceConfig, TrackUpdate

    step, b0 = 400_000_000, 1_000_000_000_000
    hist, _ = walking_scene(6, seed=8)
    results = {}
    for k in ks:
        service = PredictionService.from_config(ServiceConfig(model_path=str(checkpoint), num_modes=k), log=lambda *_: None)
        for j in range(8):
            stamp = b0 - (7 - j) * step
            service.ingest_tracks(TrackUpdate.observations(np.arange(6), hist[j], stamp, "map"), stamp)
        results[k] = (service, service.tick(b0 + round(service.config.tick_delay_s * 1e9)))
    return results


def test_one_mode_at_the_service_is_the_most_likely_path(small_checkpoint) -> None:
    results = service_ticks(small_checkpoint)
    (_, one), (service3, three) = results[1], results[3]
    assert one.paths.shape[0] == 1 and three.paths.shape[0] == 3 and len(one.ids) == 6
    np.testing.assert_array_equal(one.ids, three.ids)
    np.testing.assert_allclose(one.paths[0], three.paths[0], atol=1e-6)
    assert three.ranked and one.ranked
    np.testing.assert_allclose(three.probabilities.sum(axis=0), 1.0, atol=1e-6)
    assert (np.diff(three.probabilities, axis=0) <= 0).all()
    np.testing.assert_allclose(one.probabilities[0], three.probabilities[0], atol=1e-6)
    # The service's model on the same window: its most probable mode is the one published.
    pred = service3.predictor.predict(three.history)
    best = np.argmax(pred.probabilities[:, pred.predicted], axis=0)
    assert (best == 0).all()
    np.testing.assert_allclose(one.paths[0], pred.paths[0][:, pred.predicted], atol=1e-5)
    assert not np.allclose(pred.paths[0][:, pred.predicted], pred.paths[1][:, pred.predicted], atol=1e-3)


# --- ablation switches ----------------------------------------------------------------------------------------------------------


def _with(batch: GraphBatch, **changes) -> GraphBatch:
    return GraphBatch(**{**batch.__dict__, **changes})


def test_without_codes_the_codes_take_no_part() -> None:
    """use_codes=False: no codes, no Eo masking, no gap-aware velocity: changing them changes nothing."""
    batch = _batch(20, gap_prob=0.4)
    assert (batch.codes[..., 0][batch.node_mask[:, None].expand_as(batch.codes[..., 0])] == 0).any()  # gaps
    other = _with(batch, codes=torch.ones_like(batch.codes), last_velocity=torch.randn_like(batch.last_velocity))
    for prior in (False, True):
        torch.manual_seed(0)
        off = STGNIT(ModelConfig(use_codes=False, velocity_prior=prior))
        torch.manual_seed(0)
        on = STGNIT(ModelConfig(use_codes=True, velocity_prior=prior))
        on.load_state_dict(off.state_dict())  # the same weights
        with torch.no_grad():
            a, la = off(batch)
            b, lb = off(other)
            torch.testing.assert_close(a, b, atol=1e-6, rtol=0)
            torch.testing.assert_close(la, lb, atol=1e-6, rtol=0)
            c, _ = on(batch)
            d, _ = on(other)
        mask = batch.predict[:, None, None, :, None].expand_as(a)
        assert (c - d)[mask].abs().max() > 1e-3  # with codes, the codes matter
        assert (a - c)[mask].abs().max() > 1e-3  # gapped input: codes off and on give different outputs


def test_without_codes_edges_are_not_masked() -> None:
    torch.manual_seed(0)
    model = STGNIT(ModelConfig(use_codes=False))
    batch = _batch(21, gap_prob=0.4, obstacles=False)
    pairs = model.connected_pairs(batch)
    b, i, j = pairs.T
    feats = batch.features
    with torch.no_grad():
        got = model.encode_edges(feats, batch.codes, pairs)
        plain = model.GRU_af(model.phi_ee(feats[b, :, i] - feats[b, :, j]))[0]  # V_i - V_j, a gap a plain zero pad
    torch.testing.assert_close(got, plain, atol=1e-6, rtol=0)
    model.config = replace(model.config, use_codes=True)
    with torch.no_grad():
        assert (model.encode_edges(feats, batch.codes, pairs) - plain).abs().max() > 1e-3


def test_without_clustering_nodes_are_shuffled_deterministically() -> None:
    hist, _ = walking_scene(10, seed=5)
    shuffled = OrderingConfig(enabled=False, shuffle=True)
    order = scene_order(hist, shuffled)
    assert sorted(order.tolist()) == list(range(10))
    assert not np.array_equal(order, np.arange(10))
    assert not np.array_equal(order, scene_order(hist, OrderingConfig()))
    assert not np.array_equal(order, dbscan_order(hist[-1], hist[-1] - hist[-2], OrderingConfig(enabled=False)))  # not spatial
    np.testing.assert_array_equal(scene_order(hist.copy(), shuffled), order)  # the same scene, the same order
    with_obstacles = scene_order(hist, shuffled, np.array([[0.0, 0.0], [1.0, 2.0]]))
    assert sorted(with_obstacles.tolist()) == list(range(12))


def test_obstacle_nodes_change_the_second_pass_and_without_them_it_is_the_first() -> None:
    predictor = predictor_for(ModelConfig(), seed=2)
    hist, _ = walking_scene(8, seed=9, gap_prob=0.2)
    nodes = ObstacleNodes(wall_map(), predictor.config.obstacles)
    pred = predictor.predict(hist, nodes)
    ok = pred.predicted
    assert len(pred.obstacles) > 0
    assert np.abs(pred.paths[:, :, ok] - pred.first_pass[:, :, ok]).max() > 1e-3
    only_first = predictor.predict(hist, nodes, use_obstacles=False)
    assert len(only_first.obstacles) == 0
    np.testing.assert_allclose(only_first.paths, pred.first_pass, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(only_first.paths, only_first.first_pass, atol=0, equal_nan=True)
    predictor.config = replace(predictor.config, obstacles=ObstacleConfig(enabled=False))  # the same as a config switch
    off = predictor.predict(hist, nodes)
    assert len(off.obstacles) == 0
    np.testing.assert_allclose(off.paths, pred.first_pass, atol=1e-6, equal_nan=True)


# --- training -------------------------------------------------------------------------------------------------------------------

MODULES = ("phi_ne", "phi_noe", "phi_ee", "phi_eoe", "GRU_vf", "GRU_af", "STGCN", "TECN", "BiGRU", "MLP", "ModeScorer")


@pytest.mark.parametrize("variant", ["default", "bidirectional"])
def test_every_module_gets_a_gradient(variant: str) -> None:
    torch.manual_seed(0)
    model = STGNIT(ModelConfig(compensation_bidirectional=variant == "bidirectional"))
    batch = _batch(30, gap_prob=0.3)
    assert len(model.connected_pairs(batch)) > 0 and batch.is_obstacle.any()
    pred, logits = model(batch)
    loss, _ = stgnit_loss(pred, logits, batch, mode_weight=0.5)
    loss.backward()
    for name in MODULES:
        module = getattr(model, name)
        for pname, p in module.named_parameters():
            if (name, pname) == ("ModeScorer", "net.2.bias"):
                # A shift of every mode's logit leaves the softmax unchanged: no gradient by construction (round-off only).
                assert p.grad is None or p.grad.abs().max() < 1e-6
                continue
            assert p.grad is not None and p.grad.abs().max() > 1e-7, f"{name}.{pname} gets no gradient"


def interacting_scenes(count: int, seed: int) -> list:
    """Walkers (test/conftest.py walking_scene, with gaps) and, in each scene, a follower 0.8 m behind walker 0."""
    scenes = []
    for s in range(count):
        hist, fut = walking_scene(3 + s % 4, seed=seed + s, gap_prob=0.2)
        v = (fut[-1, 0] - hist[-1, 0]) / 12.0
        back = 0.8 * v / max(np.linalg.norm(v), 1e-3)
        hist = np.concatenate([hist, hist[:, :1] - back], axis=1)
        fut = np.concatenate([fut, fut[:, :1] - back], axis=1)
        scenes.append(prepare_scene(hist, prediction_condition(hist), OrderingConfig(), future=fut)[0])
    return scenes


FROZEN = ("phi_ne", "phi_noe", "phi_ee", "phi_eoe", "GRU_vf", "GRU_af", "STGCN", "TECN")


def _train(frozen: bool, train: list, test: GraphBatch, steps: int = 60, seed: int = 0) -> float:
    torch.manual_seed(seed)
    model = STGNIT(ModelConfig(gru_hidden=16, bigru_hidden=16, mlp_hidden=32))
    if frozen:  # encoders and graph stay at their initial weights: only the decoder learns
        for name in FROZEN:
            getattr(model, name).requires_grad_(False)
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=3e-3)
    for k in range(steps):
        lo = (k * 16) % len(train)
        batch = collate(train[lo : lo + 16])
        pred, logits = model(batch)
        loss, _ = stgnit_loss(pred, logits, batch, 0.5)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        pred, logits = model(test)
    return stgnit_loss(pred, logits, test, 0.0)[1]["ade"]


@pytest.mark.slow  # seconds of training / export / DDS: `make test` runs it, `make test-fast` does not
def test_full_training_beats_a_decoder_only_run() -> None:
    train, test = interacting_scenes(64, seed=100), collate(interacting_scenes(32, seed=1000))
    full = _train(False, train, test)
    decoder_only = _train(True, train, test)
    assert full < 0.85 * decoder_only, (full, decoder_only)


# --- checkpoints of the first network ------------------------------------------------------------------------------------------


def test_a_checkpoint_of_the_first_network_still_loads(tmp_path) -> None:
    """A checkpoint written before v2 (its config has none of the v2 keys) loads as the first network and runs."""
    from stgnit_ros.config import LEGACY_MODEL

    legacy = ModelConfig(**LEGACY_MODEL)
    torch.manual_seed(0)
    model = STGNIT(legacy)
    config = StgnitConfig(model=legacy).to_dict()
    for key in ("compensation", "compensation_bidirectional", "adjacency", "edge_message", "mode_head", "mode_loss_weight"):
        del config["model"][key]
    del config["ordering"]["shuffle"]
    path = tmp_path / "old.pt"
    torch.save({"config": config, "state_dict": model.state_dict(), "meta": {}}, path)
    predictor = TwoPassPredictor.load(path)
    cfg = predictor.config.model
    assert (cfg.compensation, cfg.adjacency, cfg.edge_message, cfg.mode_head) == ("fill", "scalar", False, False)
    assert not predictor.ranked and predictor.model.ModeScorer is None
    hist, _ = walking_scene(6, seed=1, gap_prob=0.3)
    pred = predictor.predict(hist)
    assert np.isfinite(pred.paths[:, :, pred.predicted]).all()
    np.testing.assert_allclose(pred.probabilities[:, pred.predicted], 1.0 / 3.0)
    # A config file (not a checkpoint) without those keys means the current defaults.
    assert StgnitConfig.from_dict({"model": {}}).model == ModelConfig()


# --- training samples ------------------------------------------------------------------------------------------------------------


def _window(seed: int, grid: OccupancyMap | None):
    from stgnit_ros.core.history import observed_mask
    from stgnit_ros.data.eth_ucy import Window

    hist, fut = walking_scene(7, seed=seed, gap_prob=0.3)
    predict = prediction_condition(hist)
    return Window(hist, fut, predict, predict & observed_mask(fut).all(axis=0), np.arange(7), 0, "synthetic", grid)


def test_training_second_pass_has_the_obstacle_nodes_of_inference() -> None:
    """two_pass_scenes: obstacle nodes from the model's own first pass, as the predictor chooses them."""
    from stgnit_ros.data.samples import TrainingSamples, two_pass_scenes

    cfg = StgnitConfig()
    torch.manual_seed(4)
    model = STGNIT(cfg.model)
    grid = wall_map()
    ws = [_window(40 + s, grid if s != 1 else None) for s in range(3)]
    samples = TrainingSamples(ws, cfg.ordering, cfg.obstacles)
    scenes = two_pass_scenes(model, samples, [0, 1, 2], "cpu")
    assert model.training  # two_pass_scenes leaves the mode as it found it
    predictor = TwoPassPredictor(model, cfg)  # (puts the model in eval mode)
    nodes = ObstacleNodes(grid, cfg.obstacles)
    preds = predictor.predict_many([w.history for w in ws], [nodes if w.grid is not None else None for w in ws], [w.predict for w in ws])
    for scene, pred in zip(scenes, preds):
        got = scene.features[0, scene.is_obstacle, :2] + scene.origin  # obstacle nodes, world
        want = pred.obstacles
        assert len(got) == len(want)
        order = lambda p: p[np.lexsort((p[:, 1], p[:, 0]))]  # noqa: E731
        np.testing.assert_allclose(order(got), order(want), atol=1e-5)
    assert len(preds[0].obstacles) > 0 and len(preds[1].obstacles) == 0


@pytest.mark.parametrize(("flip", "scale"), [(False, None), (True, None), (True, 1.4), (False, 0.7)])
def test_augmentation_rotates_and_mirrors_the_whole_scene(flip: bool, scale: float | None) -> None:
    """augment_batch on the batch = the scene built from the rotated (mirrored, scaled) world coordinates."""
    from stgnit_ros.core.graph import build_scene, scene_origin
    from stgnit_ros.data.samples import augment_batch

    hist, fut = walking_scene(5, seed=3, gap_prob=0.3)
    predict = prediction_condition(hist)
    obst = np.array([[1.0, 2.0], [-0.5, 0.3]])
    angle = 0.7
    origin = scene_origin(hist)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]) @ np.diag([-1.0 if flip else 1.0, 1.0])
    rot = rot * (scale or 1.0)

    def move(p: np.ndarray) -> np.ndarray:
        return (p - origin) @ rot.T + origin

    scales = None if scale is None else np.array([scale])
    got = augment_batch(collate([build_scene(hist, predict, obst, fut)]), np.array([angle]), np.array([flip]), scales)
    want = collate([build_scene(move(hist), predict, move(obst), move(fut))])
    for name in ("features", "last_position", "last_velocity", "future"):
        torch.testing.assert_close(getattr(got, name), getattr(want, name), atol=1e-5, rtol=0, msg=name)
    torch.testing.assert_close(got.codes, want.codes)


def test_expected_ade_term_is_the_probability_weighted_ade() -> None:
    """``expected_weight`` adds sum_k softmax(logits)_k * ADE_k over scored nodes; 0 leaves the loss as it was."""
    torch.manual_seed(1)
    model = STGNIT(ModelConfig())
    batch = _batch(12, gap_prob=0.2)
    pred, logits = model(batch)
    base, parts = stgnit_loss(pred, logits, batch, 0.5)
    assert "expected_ade" not in parts
    with_term, parts2 = stgnit_loss(pred, logits, batch, 0.5, expected_weight=2.0)
    err = torch.linalg.norm(pred - batch.future.unsqueeze(1), dim=-1).mean(dim=2)  # [B, K, N]
    mask = batch.future_mask.to(err.dtype)
    by_hand = float(((torch.softmax(logits, 1) * err).sum(1) * mask).sum() / mask.sum())
    assert abs(parts2["expected_ade"] - by_hand) < 1e-6
    assert abs(float(with_term) - float(base) - 2.0 * by_hand) < 1e-5
    # It lies between the best mode's ADE and the worst's, and it reaches the mode scorer.
    assert parts2["ade"] - 1e-6 <= parts2["expected_ade"] <= float((err.max(1).values * mask).sum() / mask.sum()) + 1e-6
    model.zero_grad()
    (with_term - base).backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.ModeScorer.parameters())
    # Detached probabilities: the same value, but the term no longer reaches the mode scorer.
    pred, logits = model(batch)
    detached, parts3 = stgnit_loss(pred, logits, batch, 0.0, expected_weight=2.0, expected_detach=True)
    assert abs(parts3["expected_ade"] - by_hand) < 1e-6
    model.zero_grad()
    detached.backward()
    assert all(p.grad is None or p.grad.abs().max() == 0 for p in model.ModeScorer.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.MLP.parameters())
