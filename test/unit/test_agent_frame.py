"""Agent-centric frames and anchored modes of the network (``ModelConfig.agent_frame`` / ``anchors``),
the fitted motion they start from (``core/motion.py``) and the w/o-code switch's zero pads."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stgnit_ros.config import ModelConfig
from stgnit_ros.core.baselines import cvm
from stgnit_ros.core.graph import MOTION_FIT_STEPS, GraphBatch, build_scene, collate
from stgnit_ros.core.history import prediction_condition
from stgnit_ros.core.model import STGNIT
from stgnit_ros.core.motion import extrapolate, fit_motion
from stgnit_ros.data.samples import augment_batch
from test.conftest import walking_scene

OBSTACLES = np.array([[0.0, 1.0], [2.0, -1.5], [-1.0, -2.0]])


def _scene(seed: int = 3, n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    hist, fut = walking_scene(n, seed=seed, gap_prob=0.25)
    hist[:-1, 2] = np.nan  # seen at t0 only: a neighbour, not predicted
    return hist, fut


def _rotate(points: np.ndarray, angle: float, shift: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return points @ rot.T + shift


def _world_paths(model: STGNIT, hist: np.ndarray, obstacles: np.ndarray | None) -> np.ndarray:
    """``[K, T_pred, N, 2]`` world paths of the network on one scene, node order as given (no DBSCAN)."""
    scene = build_scene(hist, prediction_condition(hist), obstacles)
    with torch.no_grad():
        paths, _ = model(collate([scene]))
    n = hist.shape[1]
    return paths[0, :, :, :n].numpy().astype(np.float64) + scene.origin


def _perturbed(config: ModelConfig, seed: int = 0) -> STGNIT:
    """A network with every weight random (the anchored residual head too, so the residuals are not zero)."""
    torch.manual_seed(seed)
    model = STGNIT(config).eval()
    with torch.no_grad():
        for p in model.MLP[-1].parameters():
            p.normal_(0.0, 0.3)
    return model


@pytest.mark.parametrize("anchors", [False, True])
@pytest.mark.parametrize("with_obstacles", [False, True])
def test_agent_frame_turns_and_moves_with_the_scene(anchors: bool, with_obstacles: bool) -> None:
    """Rotating and translating the whole scene (tracks and obstacle nodes) rotates and translates every
    predicted path, to 1e-5, in the same node order. Catches: any node or edge feature, decoded step, anchor or
    mode-scorer input left in the world orientation or at absolute positions (the scene-frame network, checked
    below, is not equivariant)."""
    model = _perturbed(ModelConfig(agent_frame=True, anchors=anchors, guess_mode=1, velocity_prior=True))
    hist, _ = _scene()
    obst = OBSTACLES if with_obstacles else None
    want = _world_paths(model, hist, obst)
    assert np.isfinite(want[:, :, prediction_condition(hist)]).all()
    for angle, shift in ((0.7, np.array([30.0, -12.0])), (-2.4, np.array([-500.0, 250.0])), (np.pi, np.zeros(2))):
        moved = _rotate(hist, angle, shift)
        got = _world_paths(model, moved, None if obst is None else _rotate(obst, angle, shift))
        ok = prediction_condition(hist)
        np.testing.assert_allclose(got[:, :, ok], _rotate(want[:, :, ok], angle, shift), atol=1e-5, rtol=0)
    # The scene-frame network (v2) on the same scene: its predictions do depend on the orientation.
    plain = _perturbed(ModelConfig(agent_frame=False, anchors=anchors, guess_mode=1, velocity_prior=True))
    base = _world_paths(plain, hist, obst)
    turned = _world_paths(plain, _rotate(hist, 0.7, np.zeros(2)), None if obst is None else _rotate(obst, 0.7, np.zeros(2)))
    ok = prediction_condition(hist)
    assert np.abs(turned[:, :, ok] - _rotate(base[:, :, ok], 0.7, np.zeros(2))).max() > 1e-3


@pytest.mark.parametrize("anchors", [False, True])
def test_speed_capped_frames_scale_a_runner_with_its_speed(anchors: bool) -> None:
    """With ``agent_speed_cap``, a lone pedestrian faster than the cap is seen in units proportional to its fitted
    speed: its history scaled by ``a`` about its t0 position (a runner ``a`` times as fast, same path shape, gaps
    included) gives the predictions scaled by ``a``, to 1e-5, turned and moved with the scene as well. Without the
    cap the network sees the runner's larger displacements and is not scale-equivariant (it slowed runners down)."""
    cap = 0.4
    hist, _ = walking_scene(1, seed=4, gap_prob=0.25)
    steps = np.arange(8)[:, None] - 7.0
    hist = np.where(np.isfinite(hist), np.stack([0.7 * steps[:, 0], 0.02 * steps[:, 0] ** 2], axis=-1)[:, None], np.nan)
    hist[-1] = 0.0  # seen at t0; 0.7 m per step (1.75 m/s), above the cap
    assert prediction_condition(hist).all()
    model = _perturbed(ModelConfig(agent_frame=True, agent_speed_cap=cap, anchors=anchors, guess_mode=1, velocity_prior=True))
    want = _world_paths(model, hist, None)
    for a, angle, shift in ((1.6, 0.0, np.zeros(2)), (2.3, 0.9, np.array([40.0, -7.0]))):
        got = _world_paths(model, _rotate(hist * a, angle, shift), None)
        np.testing.assert_allclose(got, _rotate(want * a, angle, shift), atol=1e-5, rtol=0)
    plain = _perturbed(ModelConfig(agent_frame=True, anchors=anchors, guess_mode=1, velocity_prior=True))
    assert np.abs(_world_paths(plain, hist * 1.6, None) - 1.6 * _world_paths(plain, hist, None)).max() > 1e-3


def test_frame_units_are_the_scale_below_the_cap_and_grow_with_speed_above() -> None:
    """``frame_units``: ``agent_scale`` (a plain float, so the graphs are as before) without a cap; with one,
    ``agent_scale`` for nodes at or below it (obstacle nodes: velocity 0) and ``agent_scale * speed / cap`` above."""
    assert STGNIT(ModelConfig(agent_frame=True, agent_scale=0.5)).frame_units(torch.ones(1, 3, 2)) == 0.5
    model = STGNIT(ModelConfig(agent_frame=True, agent_scale=0.5, agent_speed_cap=0.4))
    vel = torch.tensor([[[0.0, 0.0], [0.3, 0.0], [0.0, 0.4], [0.6, 0.8]]])
    np.testing.assert_allclose(model.frame_units(vel).numpy(), [[0.5, 0.5, 0.5, 0.5 * 1.0 / 0.4]], rtol=1e-6)


def test_augmentation_turns_the_fitted_motion_with_the_scene() -> None:
    """``augment_batch`` (rotation, mirror, scale of the collated batch) gives the fitted motion and frames of the
    transformed scene built afresh, so the agent-frame network trains on what it would see. Catches headings,
    fitted velocities or positions left unturned, or turn rates not reversed by a mirror."""
    hist, fut = _scene(seed=8)
    hist[:, 0] = hist[-1, 0] + 0.3 * np.stack([np.sin(np.arange(8.0) / 2), np.zeros(8)], axis=-1)  # a curving track
    scene = build_scene(hist, prediction_condition(hist), OBSTACLES, fut)
    batch = collate([scene] * 3)
    angles, flips, scales = np.array([0.3, 2.0, -1.1]), np.array([False, True, True]), np.array([1.0, 1.3, 0.8])
    aug = augment_batch(batch, angles, flips, scales)
    assert batch.fit_turn.abs().max() > 1e-3  # the turn rate takes part
    for b in range(3):
        sign = np.array([-1.0 if flips[b] else 1.0, 1.0])
        origin = scene.origin

        def move(p: np.ndarray, b: int = b, sign: np.ndarray = sign, origin: np.ndarray = origin) -> np.ndarray:
            return _rotate((p - origin) * sign * scales[b], angles[b], origin)

        fresh = collate([build_scene(move(hist), prediction_condition(hist), move(OBSTACLES), move(fut), origin=origin)])
        for key in ("features", "fit_position", "fit_velocity", "heading", "fit_turn", "fit_lag", "future"):
            torch.testing.assert_close(getattr(aug, key)[b], getattr(fresh, key)[0], atol=1e-5, rtol=1e-5, msg=key)


@pytest.mark.parametrize("anchors", [False, True])
def test_rotation_augmentation_keeps_the_agent_frame_network_equivariant(anchors: bool) -> None:
    """A rotated batch (training's augmentation) gives the rotated paths: rotation augmentation is no longer the
    network's only route to rotation invariance."""
    model = _perturbed(ModelConfig(agent_frame=True, anchors=anchors, anchor_turn=anchors, guess_mode=1))
    hist, fut = _scene(seed=8)
    batch = collate([build_scene(hist, prediction_condition(hist), OBSTACLES, fut)] * 2)
    angles, none = np.array([0.4, -2.5]), np.array([False, False])
    with torch.no_grad():
        paths, _ = model(batch)
        got, _ = model(augment_batch(batch, angles, none))
    want = augment_batch(GraphBatch(**{**batch.__dict__, "future": paths[:, 0]}), angles, none).future
    mask = batch.predict[:, None, :, None].expand_as(want)
    torch.testing.assert_close(got[:, 0][mask], want[mask], atol=1e-5, rtol=0)


@pytest.mark.parametrize("agent_frame", [False, True])
@pytest.mark.parametrize("turn", [False, True])
def test_anchored_modes_are_the_fitted_fan_when_the_residual_head_is_zero(agent_frame: bool, turn: bool) -> None:
    """With the residual head at its initialisation (zero) the network's modes are exactly the fitted fan:
    least-squares constant velocity over the last observed steps from the fitted t0 position, turned by
    0 (the single guess's slot) and +-theta (and by the fitted turn rate with ``anchor_turn``), whatever the
    other weights. Catches an anchor from the last observation or the two-point velocity, a fan in the
    wrong slots, or a residual head that does not start at zero."""
    cfg = ModelConfig(agent_frame=agent_frame, anchors=True, anchor_turn=turn, anchor_angle_deg=12.0, guess_mode=1)
    torch.manual_seed(1)
    model = STGNIT(cfg).eval()
    assert float(model.MLP[-1].weight.detach().abs().max()) == 0.0
    hist, _ = _scene(seed=5)
    hist[2:6, 4] = hist[2:6, 4] + np.array([0.0, 0.3]) * np.arange(4)[:, None] ** 2 / 9  # a curving track
    got = _world_paths(model, hist, OBSTACLES)
    fit = fit_motion(hist, last_observed=MOTION_FIT_STEPS, turn=True)
    theta = np.deg2rad(12.0)
    ok = prediction_condition(hist)
    assert abs(fit.turn[ok]).max() > 1e-3
    for k, angle in enumerate((theta, 0.0, -theta)):
        want = extrapolate(fit, cfg.t_pred, angle, use_turn=turn)
        np.testing.assert_allclose(got[k][:, ok], want[:, ok], atol=1e-5, rtol=0)


@pytest.mark.parametrize("agent_frame", [False, True])
def test_without_an_anchored_lead_the_lead_mode_is_constant_velocity(agent_frame: bool) -> None:
    """``anchor_lead: false``: with the residual head zero the lead mode (the single guess's slot) is constant
    velocity from the last observation (the velocity prior) and the other modes are the fitted fan. Catches the
    lead mode left on the fan, the fan moved off the other modes, or a lead path from the fitted t0 position."""
    cfg = ModelConfig(agent_frame=agent_frame, anchors=True, anchor_lead=False, anchor_angle_deg=12.0, guess_mode=1,
                      velocity_prior=True)
    torch.manual_seed(1)
    model = STGNIT(cfg).eval()
    hist, _ = _scene(seed=5)
    hist[2:6, 4] = hist[2:6, 4] + np.array([0.0, 0.3]) * np.arange(4)[:, None] ** 2 / 9  # a curving track
    got = _world_paths(model, hist, OBSTACLES)
    ok = prediction_condition(hist)
    fit = fit_motion(hist, last_observed=MOTION_FIT_STEPS)
    np.testing.assert_allclose(got[1][:, ok], cvm(hist, cfg.t_pred)[0][:, ok], atol=1e-5, rtol=0)
    for k, angle in ((0, np.deg2rad(12.0)), (2, -np.deg2rad(12.0))):
        np.testing.assert_allclose(got[k][:, ok], extrapolate(fit, cfg.t_pred, angle)[:, ok], atol=1e-5, rtol=0)
    assert np.abs(got[1][:, ok] - extrapolate(fit, cfg.t_pred, 0.0)[:, ok]).max() > 1e-3  # the two leads differ here


def test_learned_anchor_angles_train_and_start_at_the_fan() -> None:
    """``anchor_learned``: the angles are parameters (in the state dict), start at the configured fan and receive a
    gradient. Catches angles frozen as a buffer or started elsewhere."""
    model = STGNIT(ModelConfig(anchors=True, anchor_learned=True, anchor_angle_deg=10.0, guess_mode=None))
    assert "anchor_angles" in model.state_dict()
    np.testing.assert_allclose(model.anchor_angles.detach().numpy(), np.deg2rad([0.0, 10.0, -10.0]), atol=1e-7)
    hist, fut = _scene(seed=2)
    batch = collate([build_scene(hist, prediction_condition(hist), None, fut)])
    paths, _ = model(batch)
    paths[:, 1:].sum().backward()
    assert float(model.anchor_angles.grad.abs().max()) > 0
    assert "anchor_angles" not in STGNIT(ModelConfig(anchors=True)).state_dict()  # fixed angles: not a weight


def test_fitted_motion_averages_out_jitter_and_skips_gaps() -> None:
    """Least-squares constant velocity: exact on a straight track with gaps, and on a 5 cm jittered straight walker
    much closer to the true velocity than the two-point difference. Catches a fit that reads the gap pads or only the
    last two points."""
    t = np.arange(8.0)
    line = np.stack([1.0 + 0.48 * t, -2.0 + 0.1 * t], axis=-1)[:, None]
    gapped = line.copy()
    gapped[[1, 4, 6]] = np.nan
    fit = fit_motion(gapped)
    np.testing.assert_allclose(fit.velocity[0], [0.48, 0.1], atol=1e-12)
    np.testing.assert_allclose(fit.position[0], line[-1, 0], atol=1e-12)
    rng = np.random.default_rng(0)
    noisy = line + rng.normal(0, 0.05, (8, 200, 2))
    fit = fit_motion(noisy)
    two_point = noisy[-1] - noisy[-2]
    err_fit = np.linalg.norm(fit.velocity - [0.48, 0.1], axis=-1).mean()
    err_two = np.linalg.norm(two_point - [0.48, 0.1], axis=-1).mean()
    assert err_fit < 0.3 * err_two
    last4 = fit_motion(gapped, last_observed=3)  # t = 3, 5, 7
    assert last4.count[0] == 3


def test_without_codes_gaps_are_zero_pads_in_the_agent_frame() -> None:
    """w/o code with the agent frame: a gap is a plain zero in the network's own input frame (not the scene origin
    turned into the agent's frame), and the scene-frame features are zero there too."""
    hist, _ = _scene(seed=4)
    scene = build_scene(hist, prediction_condition(hist))
    gaps = ~np.isfinite(hist).all(axis=-1)
    assert gaps.any()
    np.testing.assert_array_equal(scene.features[..., :2][gaps], 0.0)
    model = STGNIT(ModelConfig(use_codes=False, agent_frame=True))
    inputs = model.node_inputs(collate([scene]))[0, :, : hist.shape[1]].numpy()
    np.testing.assert_array_equal(inputs[..., :2][gaps], 0.0)
    assert np.abs(inputs[..., :2][~gaps]).max() > 0.1


def test_winner_on_ade_plus_fde() -> None:
    """``winner="ade_fde"``: best-of-K trains (and the cross-entropy targets) the mode of least ADE + FDE, not the one of
    least ADE. Mode 0 is closer on average but ends far off; mode 1 ends on the truth."""
    from stgnit_ros.core.model import stgnit_loss

    hist, fut = _scene(seed=2, n=3)
    batch = collate([build_scene(hist, prediction_condition(hist), None, fut)])
    truth = batch.future  # [1, T, N, 2]
    t = torch.arange(1, 13, dtype=torch.float32)[None, :, None, None] / 12
    mode0 = truth + torch.tensor([0.0, 1.0]) * t**16 * 3.0  # near until the end, 3 m off at the end
    mode1 = truth + torch.tensor([1.0, 0.0]) * (1 - t)  # 1 m off early, exact at the end
    pred = torch.stack([mode0, mode1], dim=1)  # [1, 2, T, N, 2]
    logits = torch.zeros(1, 2, batch.future.shape[2])
    ade_parts = stgnit_loss(pred, logits, batch, 0.0)[1]
    fde_parts = stgnit_loss(pred, logits, batch, 0.0, winner="ade_fde")[1]
    err = torch.linalg.norm(pred - truth[:, None], dim=-1).mean(dim=2)[0]  # [2, N]
    mask = batch.future_mask[0]
    assert (err[0] < err[1])[mask].all()
    assert ade_parts["ade"] == pytest.approx(float(err[0][mask].mean()), rel=1e-5)
    assert fde_parts["ade"] == pytest.approx(float(err[1][mask].mean()), rel=1e-5)
