"""The inference shortcuts give the outputs of the straightforward computation (within 1e-5).

Shortcuts: ``GapFillGRU.fast`` (the first network's compensation, ``compensation="fill"``:
blocks of rows, ``h = 0`` folded into the first step, no last update for edges), the scalar
ST-GCN's sparse messages, and the predictor's pass 2 reusing pass 1's pedestrian nodes and
pedestrian-pedestrian edges (for the current default network and the first one). The reference is the
definition: per scene, ``prepare_scene`` -> ``collate`` -> ``STGNIT.forward``
with autograd on (the plain GRU loops), obstacle nodes from the pass-1 points,
pass 2 computed from scratch.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from stgnit_ros.config import LEGACY_MODEL, ModelConfig, StgnitConfig
from stgnit_ros.core.graph import collate
from stgnit_ros.core.history import prediction_condition
from stgnit_ros.core.model import STGNIT, GapFillGRU
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.ordering import inverse_permutation
from stgnit_ros.core.predictor import TwoPassPredictor, prepare_scene
from stgnit_ros.core.stopping import stop_at_obstacles
from test.conftest import walking_scene


def reference_pass(predictor: TwoPassPredictor, history: np.ndarray, predict: np.ndarray, obstacles: np.ndarray | None) -> np.ndarray:
    """``[K, T_pred, N, 2]`` world paths of one scene, computed the plain way."""
    scene, order = prepare_scene(history, predict, predictor.config.ordering, obstacles)
    model = predictor.model
    saved = model.config
    used = predictor.config.model
    model.config = replace(saved, edge_radius=used.edge_radius, obstacle_edge_radius=used.obstacle_edge_radius,
                           edge_radius_min_pedestrians=used.edge_radius_min_pedestrians)
    try:
        with torch.enable_grad():
            out, logits = model(collate([scene]))
    finally:
        model.config = saved
    inv = inverse_permutation(order)[: history.shape[1]]
    paths = out[0].detach().numpy().astype(np.float64)[:, :, inv] + scene.origin  # [K, T_pred, N, 2], input order
    probs = torch.softmax(logits[0].detach(), dim=0).numpy().astype(np.float64)[:, inv]  # [K, N]
    # Most likely mode first (stable: equal probabilities keep the model's order).
    rank = np.argsort(-probs, axis=0, kind="stable")
    paths = np.take_along_axis(paths, rank[:, None, :, None], axis=0)
    probs = np.take_along_axis(probs, rank, axis=0)
    paths[:, :, ~predict] = np.nan
    probs[:, ~predict] = np.nan
    return paths, probs


def reference_two_pass(
    predictor: TwoPassPredictor, history: np.ndarray, nodes: ObstacleNodes | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(final paths [K, T_pred, N, 2], their probabilities [K, N], obstacle nodes)`` of one scene by the definition."""
    predict = prediction_condition(history)
    first, probs = reference_pass(predictor, history, predict, None)
    if nodes is None or not predict.any():
        return first, probs, np.zeros((0, 2))
    chosen = nodes.select(first[:, :, predict].reshape(-1, 2))
    if len(chosen) == 0:
        return first, probs, chosen
    paths, probs = reference_pass(predictor, history, predict, chosen)
    if predictor.config.obstacles.stop_at_obstacles:  # the definition ends with the stop layer (core/stopping.py)
        paths, _ = stop_at_obstacles(paths, history[-1], nodes.grid, nodes.transform)
    return paths, probs, chosen


def pillars(seed: int) -> OccupancyMap:
    rng = np.random.default_rng(seed)
    occ = np.zeros((160, 160), dtype=bool)
    for r, c in rng.integers(0, 157, (60, 2)):
        occ[r : r + 3, c : c + 3] = True
    return OccupancyMap(occ, 0.1, np.array([-8.0, -8.0]), "map")


def scenes(count: int) -> list[np.ndarray]:
    out = []
    for s in range(count):
        hist, _ = walking_scene(2 + 5 * s, seed=10 + s, gap_prob=0.3)
        if s == 1:
            hist[:-1, 0] = np.nan  # seen at t0 only: a neighbour, not predicted
        if s == 2:
            hist[-1, 1] = np.nan  # not seen at t0
        out.append(hist)
    return out


VARIANTS = ["default", "velocity_prior", "radius", "obstacle_radius", "radius_when_crowded", "no_codes", "bidirectional", "legacy",
            "legacy_radius"]


@pytest.mark.parametrize("variant", VARIANTS)
def test_two_pass_predictor_equals_the_definition(variant: str) -> None:
    torch.manual_seed(1)
    model_cfg = ModelConfig(velocity_prior=variant == "velocity_prior", use_codes=variant != "no_codes",
                            compensation_bidirectional=variant == "bidirectional")
    if variant.startswith("legacy"):  # the first network: GapFillGRU.fast at inference, scalar adjacency, no mode head
        model_cfg = replace(model_cfg, **LEGACY_MODEL)
        assert isinstance(STGNIT(model_cfg).GRU_vf, GapFillGRU)
    config = StgnitConfig(model=model_cfg)
    predictor = TwoPassPredictor(STGNIT(model_cfg), config)
    if variant in ("radius", "legacy_radius"):
        predictor.config = replace(config, model=replace(model_cfg, edge_radius=2.5))
    if variant == "obstacle_radius":
        predictor.config = replace(config, model=replace(model_cfg, edge_radius=None, obstacle_edge_radius=1.0))
    if variant == "radius_when_crowded":  # scenes of 2 to 27 tracks: the radii apply to some of them only
        limits = {"edge_radius": 2.5, "obstacle_edge_radius": 1.0, "edge_radius_min_pedestrians": 12}
        predictor.config = replace(config, model=replace(model_cfg, **limits))
    grid = ObstacleNodes(pillars(0), config.obstacles)
    hists = scenes(6)
    nodes = [grid if s % 3 != 2 else None for s in range(len(hists))]
    fast = predictor.predict_many(hists, nodes, batch_size=4)  # batches of 4 and 2: padding, a subset in pass 2
    used_obstacles = 0
    for hist, node, got in zip(hists, nodes, fast):
        want, probs, chosen = reference_two_pass(predictor, hist, node)
        np.testing.assert_array_equal(got.obstacles, chosen)
        np.testing.assert_allclose(got.paths, want, atol=1e-5, rtol=0, equal_nan=True)
        np.testing.assert_allclose(got.probabilities, probs, atol=1e-5, rtol=0, equal_nan=True)
        used_obstacles += len(chosen)
    assert used_obstacles > 0  # pass 2 ran
    assert set(predictor.timings) >= {"graph", "dbscan", "pass1", "obstacles", "pass2"}


def test_trained_checkpoint_equals_the_definition(small_checkpoint) -> None:
    predictor = TwoPassPredictor.load(small_checkpoint)
    hist, _ = walking_scene(40, seed=3, gap_prob=0.2)
    hist *= 2.0  # a 20 m x 20 m crowd
    nodes = ObstacleNodes(pillars(1), predictor.config.obstacles)
    got = predictor.predict(hist, nodes)
    want, probs, chosen = reference_two_pass(predictor, hist, nodes)
    assert len(chosen) > 0
    np.testing.assert_allclose(got.paths, want, atol=1e-5, rtol=0, equal_nan=True)
    np.testing.assert_allclose(got.probabilities, probs, atol=1e-5, rtol=0, equal_nan=True)


@pytest.mark.parametrize("need_hidden", [True, False])
def test_fast_gru_equals_the_loop(need_hidden: bool) -> None:
    torch.manual_seed(0)
    gru = GapFillGRU(9, 16)
    gru.BLOCK_ROWS = 7  # several blocks, the last one short
    emb = torch.randn(30, 8, 9)
    observed = (torch.rand(30, 8) > 0.3).float()
    observed[:7] = 1.0  # a block observed throughout
    observed[8] = 0.0  # a row never observed
    ref_out, ref_h = gru.reference(emb, observed)
    with torch.no_grad():
        out, h = gru(emb, observed, need_hidden=need_hidden)
    torch.testing.assert_close(out, ref_out, atol=1e-6, rtol=0)
    if need_hidden:
        torch.testing.assert_close(h, ref_h, atol=1e-6, rtol=0)
    else:
        assert h is None
    with torch.no_grad():
        soft, _ = gru(emb, observed * 0.5)  # flags other than 0/1: the plain loop
    torch.testing.assert_close(soft, gru.reference(emb, observed * 0.5)[0])


def test_pass_two_scenes_from_pass_one_equal_the_built_scenes_exactly() -> None:
    """The second pass appends its obstacle nodes to the first pass's scene (``with_obstacle_nodes``) instead of
    building the scene again: every field must equal ``build_scene`` of the same inputs bit for bit (so the network
    sees the same inputs and the outputs are identical, not just close). Catches: a pedestrian field taken from the
    wrong scene or node, an obstacle node with another origin, velocity, heading, fitted motion, code or dtype, a
    missing field."""
    from dataclasses import fields

    from stgnit_ros.core.graph import build_scene
    from stgnit_ros.core.predictor import with_obstacle_nodes

    rng = np.random.default_rng(5)
    hists = scenes(5) + [np.full((8, 3, 2), np.nan), scenes(1)[0][:, :0]]
    hists[-2][:, 1] = [2.0, -1.0]  # one pedestrian standing still among never-seen ones
    for k, hist in enumerate(hists):
        predict = prediction_condition(hist)
        for m in (0, 1, 7):
            obstacles = rng.normal(0.0, 3.0, (m, 2))
            if m:
                obstacles[0] = build_scene(hist, predict).origin  # an obstacle at the origin: the fallback heading
            want = build_scene(hist, predict, obstacles)
            got = with_obstacle_nodes(build_scene(hist, predict), obstacles)
            for f in fields(want):
                a, b = getattr(want, f.name), getattr(got, f.name)
                if a is None:
                    assert b is None, (k, m, f.name)
                    continue
                assert a.dtype == b.dtype and a.shape == b.shape, (k, m, f.name)
                np.testing.assert_array_equal(b, a, err_msg=f"scene {k}, {m} obstacles, {f.name}")
