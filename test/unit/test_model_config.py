import numpy as np
import pytest
import torch

from stgnit_ros.config import LEGACY_MODEL, ModelConfig, OrderingConfig
from stgnit_ros.core.graph import collate
from stgnit_ros.core.history import prediction_condition
from stgnit_ros.core.model import STGNIT, best_of_k_ade_loss, connected_pairs, stgnit_loss
from stgnit_ros.core.predictor import prepare_scene
from test.conftest import walking_scene

LEGACY = ModelConfig(**LEGACY_MODEL)


def _batch(seed: int, gap_prob: float = 0.3, n_scenes: int = 4):
    scenes = []
    for s in range(n_scenes):
        hist, fut = walking_scene(3 + s, seed=seed + s, gap_prob=gap_prob)
        scenes.append(prepare_scene(hist, prediction_condition(hist), OrderingConfig(), future=fut)[0])
    return collate(scenes)


def test_nan_histories_give_finite_outputs_and_gradients():
    torch.manual_seed(0)
    model = STGNIT(ModelConfig())
    hist, fut = walking_scene(6, seed=1, gap_prob=0.5)
    hist[:, 0] = np.nan  # a node never observed at all
    hist[-1, 0] = [0.0, 0.0]
    scene, _ = prepare_scene(hist, prediction_condition(hist), OrderingConfig(), obstacles=np.array([[0.0, 1.0], [2.0, 2.0]]), future=fut)
    batch = collate([scene])
    out, logits = model(batch)
    assert out.shape == (1, 3, 12, 8, 2) and torch.isfinite(out).all()
    assert logits.shape == (1, 3, 8) and torch.isfinite(logits).all()
    loss, parts = stgnit_loss(out, logits, batch, mode_weight=0.5)
    assert parts["ade"] > 0 and parts["ce"] > 0
    loss.backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)


VARIANTS = [ModelConfig(use_codes=False), ModelConfig(compensation_bidirectional=True), LEGACY, ModelConfig(edge_message=False),
            ModelConfig(edge_gru_hidden=16, bigru_hidden=32)]


def test_the_edge_gru_size_is_its_own_option() -> None:
    """Catches ``edge_gru_hidden`` resizing the node GRU too, or the default (None) changing the shipped layout."""
    light, default = STGNIT(ModelConfig(edge_gru_hidden=16)), STGNIT(ModelConfig())
    assert light.GRU_af.hidden == 16 and light.GRU_vf.hidden == 64
    assert default.GRU_af.hidden == default.GRU_vf.hidden == 64
    shapes = {k: v.shape for k, v in default.state_dict().items()}
    assert {k: v.shape for k, v in STGNIT(ModelConfig(edge_gru_hidden=64)).state_dict().items()} == shapes
    resized = {k for k, v in light.state_dict().items() if v.shape != shapes[k]}
    assert resized and all(k.startswith("GRU_af.") for k in resized)


@pytest.mark.parametrize("config", VARIANTS)
def test_variants_run(config):
    torch.manual_seed(0)
    paths, logits = STGNIT(config)(_batch(5))
    assert paths.shape == (4, 3, 12, paths.shape[3], 2) and torch.isfinite(paths).all() and torch.isfinite(logits).all()
    if not config.mode_head:
        assert (logits == 0).all()  # unranked: uniform probabilities


@pytest.mark.slow  # seconds of training / export / DDS: `make test` runs it, `make test-fast` does not
def test_a_few_training_steps_lower_the_loss():
    torch.manual_seed(0)
    model = STGNIT(ModelConfig())
    batch = _batch(0)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    with torch.no_grad():
        first = float(best_of_k_ade_loss(model(batch)[0], batch))
    for _ in range(40):
        loss = best_of_k_ade_loss(model(batch)[0], batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 0.5 * first


def test_velocity_prior_starts_at_constant_velocity():
    torch.manual_seed(0)
    model = STGNIT(ModelConfig(velocity_prior=True))
    for p in model.MLP[-1].parameters():
        torch.nn.init.zeros_(p)  # decoder outputs 0 -> pure constant velocity
    hist, _ = walking_scene(4, seed=2)
    scene, _ = prepare_scene(hist, prediction_condition(hist), OrderingConfig())
    out = model(collate([scene]))[0][0, 0].detach().numpy()  # [T_pred, N, 2] scene-relative
    steps = np.arange(1, 13)[:, None, None]
    expected = scene.last_position[None] + steps * scene.last_velocity[None]
    np.testing.assert_allclose(out, expected, atol=1e-5)


def test_edge_radii_cut_far_pairs_and_keep_near_ones():
    # Pedestrians at x = 0, 3, 10 (static, seen throughout), one obstacle at x = 1.
    hist = np.zeros((8, 3, 2))
    hist[:, :, 0] = [0.0, 3.0, 10.0]
    scene, order = prepare_scene(hist, prediction_condition(hist), OrderingConfig(enabled=False), obstacles=np.array([[1.0, 0.0]]))
    batch = collate([scene])

    def pairs(radius, obstacle_radius, min_pedestrians=0):
        """Pairs as input indices (pedestrians 0, 1, 2, obstacle 3)."""
        found = connected_pairs(batch, radius, obstacle_radius, min_pedestrians).tolist()
        return {(int(order[i]), int(order[j])) for _, i, j in found}

    everything = {(i, j) for i in range(4) for j in range(4) if i != j}
    assert pairs(None, None) == everything
    assert pairs(5.0, None) == {(0, 1), (1, 0), (0, 3), (3, 0), (1, 3), (3, 1)}  # 10 m away: no edge; obstacle as the others
    assert pairs(5.0, 1.5) == {(0, 1), (1, 0), (0, 3), (3, 0)}  # the obstacle keeps the pedestrian 1 m away only
    assert pairs(None, 1.5) == {(0, 1), (1, 0), (0, 2), (2, 0), (1, 2), (2, 1), (0, 3), (3, 0)}
    # The radii apply to scenes with at least min_pedestrians pedestrians (3 here).
    assert pairs(5.0, 1.5, min_pedestrians=3) == pairs(5.0, 1.5)
    assert pairs(5.0, 1.5, min_pedestrians=4) == everything
