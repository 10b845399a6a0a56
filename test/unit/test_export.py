"""The ONNX export (``learn/export.py``) and the ONNX Runtime backend give the torch network's outputs.

Random-initialised networks of every exportable configuration (the default, the agent frame with
anchored modes, the first network) are exported to a temporary folder and run through the
two-pass predictor by both backends on scenes of 1 to 300 pedestrians, with history gaps, with and
without obstacle nodes, and with empty edge sets; paths and mode probabilities must agree to 1e-5.
Breaks caught: a stage that does not survive the export (scatter with repeated indices, an op ORT
cannot run), a shape frozen by tracing (1 vs many scenes, nodes, edges, slots), an input of the
batch missing from a graph, a reused pass-2 encoding put in the wrong place, a stale file accepted.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from stgnit_ros.config import LEGACY_MODEL, ModelConfig, StgnitConfig
from stgnit_ros.core.inference import BackendUnavailable, load_network, onnx_paths
from stgnit_ros.core.model import STGNIT
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.predictor import TwoPassPredictor, save_checkpoint
from stgnit_ros.learn.export import example_scenes, export_checkpoint
from test.conftest import walking_scene

VARIANTS = {
    "default": {"edge_radius": 4.0, "obstacle_edge_radius": 2.0, "edge_radius_min_pedestrians": 24, "guess_mode": 1,
                "velocity_prior": True},
    "agent_frame_anchors": {"agent_frame": True, "anchors": True, "anchor_learned": True, "anchor_turn": True,
                            "edge_radius": 4.0, "obstacle_edge_radius": 2.0},
    "first_network": {**LEGACY_MODEL, "edge_radius": 3.0},
    # the lighter network measured for the node's tick (docs/results/diag/light_network.md): smaller edge GRU, Bi-GRU;
    # with anchors on the modes other than the single guess
    "light": {"agent_frame": True, "edge_gru_hidden": 16, "bigru_hidden": 32, "edge_radius": 4.0, "obstacle_edge_radius": 2.0,
              "guess_mode": 1, "velocity_prior": True, "anchors": True, "anchor_lead": False},
    # speed-normalised agent frames: each node's unit from its fitted velocity (an input of every stage)
    "speed_cap": {"agent_frame": True, "agent_speed_cap": 0.3, "edge_radius": 4.0, "obstacle_edge_radius": 2.0,
                  "edge_radius_min_pedestrians": 0, "guess_mode": 1, "velocity_prior": True},
}


def _perturb(model: STGNIT, seed: int) -> None:
    """Random weights everywhere (the anchored head starts at zero otherwise)."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(torch.randn(p.shape, generator=gen) * 0.1)


@pytest.fixture(scope="module", params=list(VARIANTS))
def exported(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    cfg = StgnitConfig(model=ModelConfig(**VARIANTS[request.param]))
    torch.manual_seed(0)
    model = STGNIT(cfg.model)
    _perturb(model, 1)
    path = tmp_path_factory.mktemp(f"onnx_{request.param}") / f"net_{request.param}.pt"
    save_checkpoint(path, model, cfg)
    result = export_checkpoint(path)
    assert result.max_abs_diff < 1e-5
    return path, request.param


def _scenes() -> list[tuple[str, np.ndarray]]:
    out = []
    for n, gap in ((1, 0.0), (2, 0.3), (9, 0.3), (40, 0.2), (300, 0.2)):
        hist, _ = walking_scene(n, seed=n, gap_prob=gap)
        out.append((f"{n} pedestrians, gaps {gap}", hist))
    far, _ = walking_scene(30, seed=5, gap_prob=0.1)
    lattice = np.stack(np.meshgrid(np.arange(6), np.arange(5)), axis=-1).reshape(-1, 2) * 10.0 - 25.0
    far = far - far[-1:] + lattice[None]  # 10 m apart at t0: with the radius, few edges or none
    out.append(("30 far apart", far))
    return out


def _compare(a, b, what: str) -> None:
    assert np.array_equal(a.predicted, b.predicted), what
    assert np.array_equal(np.isnan(a.paths), np.isnan(b.paths)), what
    np.testing.assert_allclose(a.paths, b.paths, atol=1e-5, rtol=0, err_msg=what)
    np.testing.assert_allclose(a.first_pass, b.first_pass, atol=1e-5, rtol=0, err_msg=what)
    np.testing.assert_allclose(a.probabilities, b.probabilities, atol=1e-5, rtol=0, err_msg=what)
    np.testing.assert_allclose(a.obstacles, b.obstacles, atol=1e-5, rtol=0, err_msg=what)


@pytest.mark.slow  # seconds of training / export / DDS: `make test` runs it, `make test-fast` does not
def test_onnx_runtime_equals_torch_on_random_scenes(exported: tuple[Path, str]) -> None:
    path, variant = exported
    torch_pred = TwoPassPredictor.load(path, backend="torch", threads=1)
    onnx_pred = TwoPassPredictor.load(path, backend="onnxruntime")
    assert onnx_pred.backend == "onnxruntime" and torch_pred.backend == "torch"
    _, grid = example_scenes(seed=3)
    nodes = ObstacleNodes(grid, torch_pred.config.obstacles)
    used_obstacles = 0
    for what, hist in _scenes():
        for g in (None, nodes):
            a, b = torch_pred.predict(hist, g), onnx_pred.predict(hist, g)
            _compare(a, b, f"{variant}: {what}, map {g is not None}")
            used_obstacles += len(a.obstacles)
    assert used_obstacles > 0  # the second pass ran
    # Many scenes of different sizes in one batch (padding, reuse across scenes).
    hists = [h for _, h in _scenes()[:4]]
    for a, b in zip(torch_pred.predict_many(hists, [nodes] * 4), onnx_pred.predict_many(hists, [nodes] * 4)):
        _compare(a, b, f"{variant}: batch of 4")


def test_empty_edge_sets_run(exported: tuple[Path, str]) -> None:
    """Fully connected off, a radius no pair meets: every stage gets no edge and the graphs still run."""
    path, variant = exported
    torch_pred = TwoPassPredictor.load(path, backend="torch", threads=1)
    onnx_pred = TwoPassPredictor.load(path, backend="onnxruntime")
    for p in (torch_pred, onnx_pred):
        p.config = replace(p.config, model=replace(p.config.model, edge_radius=1e-3, obstacle_edge_radius=1e-3,
                                                   edge_radius_min_pedestrians=0))
    hist, _ = walking_scene(12, seed=2, gap_prob=0.2)
    _, grid = example_scenes(seed=4)
    nodes = ObstacleNodes(grid, torch_pred.config.obstacles)
    for g in (None, nodes):
        _compare(torch_pred.predict(hist, g), onnx_pred.predict(hist, g), f"{variant}: no edges, map {g is not None}")


def test_sidecar_names_every_input_and_the_config(exported: tuple[Path, str]) -> None:
    path, _ = exported
    meta = json.loads(onnx_paths(path)["config"].read_text())
    assert StgnitConfig.from_dict(meta["config"]) == TwoPassPredictor.load(path).config
    import onnxruntime as ort

    for stage, info in meta["stages"].items():  # the sidecar lists exactly the graph's inputs, with their shapes
        sess = ort.InferenceSession(str(path.with_name(info["file"])), providers=["CPUExecutionProvider"])
        assert list(info["inputs"]) == [i.name for i in sess.get_inputs()], stage
        assert list(info["outputs"]) == [o.name for o in sess.get_outputs()], stage
    decode_inputs = meta["stages"]["decode"]["inputs"]
    for name in ("node_mask", "nodes", "hidden", "edges", "edge_slot", "sender", "slot_mask", "rows"):
        assert name in decode_inputs
    assert meta["stages"]["nodes"]["inputs"]["features"]["shape"] == ["B", 8, "N", 4]
    assert meta["stages"]["edges"]["inputs"]["pairs"]["shape"] == ["P", 3]
    assert meta["stages"]["decode"]["outputs"]["paths"] == ["B", 3, 12, "N", 2]


def test_stale_or_missing_files_are_refused(exported: tuple[Path, str], tmp_path: Path) -> None:
    path, _ = exported
    copy = tmp_path / path.name
    shutil.copy(path, copy)
    with pytest.raises(BackendUnavailable, match="stgnit-export"):
        load_network(copy, "onnxruntime")  # no exported files beside it
    for p in onnx_paths(path).values():
        shutil.copy(p, tmp_path / p.name)
    load_network(copy, "onnxruntime")
    ckpt = torch.load(copy, weights_only=False)
    ckpt["meta"] = {"retrained": True}
    torch.save(ckpt, copy)  # other weights file, same exported files
    with pytest.raises(BackendUnavailable, match="other weights"):
        load_network(copy, "onnxruntime")
    with pytest.raises(ValueError, match="backend must be one of"):
        load_network(copy, "tensorrt")


def test_edge_list_convolution_only_where_the_edge_scores_are_bounded() -> None:
    """The exported graph convolution (over the edge list, softmax without the row maximum) gives the slot form's
    outputs on the example's decode inputs, also with edge scores near its limit; above the limit, or where the
    edges are not a bounded read-out (``compensation="fill"``), the slot form is exported.
    Breaks caught: an edge counted twice or missed (wrong row, slot or sender), the self loop's weight left out,
    an overflow of the unshifted softmax accepted."""
    from stgnit_ros.learn.export import UNSHIFTED_SCORE_LIMIT, StageModule, edge_score_bound, export_form, record_stages

    torch.manual_seed(0)
    cfg = StgnitConfig(model=ModelConfig(**VARIANTS["default"]))
    model = STGNIT(cfg.model).eval()
    _perturb(model, 2)
    calls = record_stages(model, cfg)["decode"]
    args = tuple(torch.from_numpy(np.ascontiguousarray(v)) for v in calls.values())
    for target in (5.0, 0.9 * UNSHIFTED_SCORE_LIMIT):
        with torch.no_grad():
            model.GRU_af.fill.weight.mul_(target / edge_score_bound(model))
            model.GRU_af.fill.bias.mul_(target / edge_score_bound(model))
        exported, forms = export_form(model)
        assert forms == {"graph_convolution": "edge_list", "compensation": "time_major", "decoder": "skip_input"}
        assert exported is not model
        with torch.no_grad():
            want = StageModule(model, "decode", list(calls))(*args)
            got = StageModule(exported, "decode", list(calls))(*args)
        for g, w in zip(got, want):
            assert torch.isfinite(g).all()
            np.testing.assert_allclose(g.numpy(), w.numpy(), atol=2e-5, rtol=1e-5)
    with torch.no_grad():
        model.GRU_af.fill.weight.mul_(2.0)
        model.GRU_af.fill.bias.mul_(2.0)
    assert edge_score_bound(model) > UNSHIFTED_SCORE_LIMIT
    assert export_form(model)[1] == {"graph_convolution": "slots", "compensation": "time_major", "decoder": "skip_input"}
    legacy = STGNIT(ModelConfig(**VARIANTS["first_network"])).eval()
    assert export_form(legacy)[1] == {"graph_convolution": "slots", "compensation": "as_trained",
                                      "decoder": "skip_input" if legacy.config.decoder_skip else "as_trained"}
    plain = STGNIT(ModelConfig(**{**VARIANTS["first_network"], "decoder_skip": False})).eval()
    assert export_form(plain) == (plain, {"graph_convolution": "slots", "compensation": "as_trained", "decoder": "as_trained"})


@pytest.mark.parametrize("bidirectional", [False, True])
def test_time_major_compensation_equals_the_trained_form(bidirectional: bool) -> None:
    """The exported compensation GRUs (time-major, read-out before the transpose) give the trained modules' node and
    edge encodings, uni- and bidirectional. Breaks caught: weights not carried over, the two directions' halves
    swapped, the last hidden state taken at the wrong step."""
    from stgnit_ros.learn.export import StageModule, export_form, record_stages

    torch.manual_seed(0)
    cfg = StgnitConfig(model=ModelConfig(**VARIANTS["default"], compensation_bidirectional=bidirectional))
    model = STGNIT(cfg.model).eval()
    _perturb(model, 3)
    exported, forms = export_form(model)
    assert forms["compensation"] == "time_major"
    calls = record_stages(model, cfg)
    for stage in ("nodes", "edges"):
        args = tuple(torch.from_numpy(np.ascontiguousarray(v)) for v in calls[stage].values())
        with torch.no_grad():
            want = StageModule(model, stage, list(calls[stage]))(*args)
            got = StageModule(exported, stage, list(calls[stage]))(*args)
        for g, w in zip(got, want):
            np.testing.assert_allclose(g.numpy(), w.numpy(), atol=1e-6, rtol=0, err_msg=stage)


@pytest.mark.parametrize("bidirectional", [False, True])
def test_skip_input_gru_equals_the_gru(bidirectional: bool) -> None:
    """The decoder's exported GRU (plain ops, the constant input columns projected once per row) gives ``nn.GRU``'s
    outputs and last states, for 0, 1 and several rows. Breaks caught: gates in the wrong order, the hidden bias of
    the new gate added before the reset, the reverse direction run forwards, the constant part taken per step."""
    from stgnit_ros.learn.export import SkipInputGRU

    torch.manual_seed(4)
    gru = torch.nn.GRU(11, 8, batch_first=True, bidirectional=bidirectional)
    form = SkipInputGRU(gru, 3)
    for rows in (0, 1, 7):
        x = torch.cat([torch.randn(rows, 12, 3), torch.randn(rows, 1, 8).expand(-1, 12, -1)], dim=-1)
        with torch.no_grad():
            (want, want_h), (got, got_h) = gru(x), form(x)
        np.testing.assert_allclose(got.numpy(), want.numpy(), atol=1e-6, rtol=0)
        np.testing.assert_allclose(got_h.numpy(), want_h.numpy(), atol=1e-6, rtol=0)
