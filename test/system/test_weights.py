"""Regression of the shipped weights: every checkpoint loads and runs, the node's default model_path exists,
and a fixed evaluation subset reproduces the figures stored by scripts/weights_fixture.py (to 1e-4)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from stgnit_ros.core.inference import onnx_paths, sha256
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.weights import default_model_path, weights_dir
from test.conftest import REPO, shared_data_root, walking_scene

RERUN = "rerun `.venv/bin/python scripts/weights_fixture.py` after retraining the weights (and commit test/data/weights_figures.json)"


def _fixture_module():
    spec = importlib.util.spec_from_file_location("weights_fixture", REPO / "scripts" / "weights_fixture.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


fixture = _fixture_module()
CHECKPOINTS = fixture.checkpoints()


def test_weights_are_shipped() -> None:
    names = {p.name for p in CHECKPOINTS}
    assert "stgnit_all.pt" in names  # it also serves the simulated test scenes (no stgnit_sim.pt in v2)
    for scene in ("eth", "hotel", "univ", "zara1", "zara2"):
        assert f"stgnit_{scene}.pt" in names
    for ablation in ("wo_code", "wo_clu"):
        assert {f"stgnit_{ablation}_hotel.pt", f"stgnit_{ablation}_univ.pt"} <= names


@pytest.mark.parametrize("path", CHECKPOINTS, ids=[p.stem for p in CHECKPOINTS])
def test_each_checkpoint_is_the_model_its_name_says(path: Path) -> None:
    """Leave-one-scene-out (never trained on the scene it is scored on), the ablation switched off, the default
    model on every ETH/UCY recording (plus the simulated scenes, from STGN-IT v2 on)."""
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    v2 = "compensation" in ckpt["config"]["model"]  # written by the v2 code (the first network's have none of its keys)
    cfg = TwoPassPredictor.load(path).config
    meta = ckpt["meta"]
    parts = path.stem.split("_")  # stgnit[_wo_code|_wo_clu]_<scene>
    scene, ablation = parts[-1], "_".join(parts[1:-1])
    if scene == "sim":
        assert meta["dataset"] == "sim"
    elif scene == "all":
        assert meta["test_scene"] == "all" and meta["dataset"] == ("eth_ucy+sim" if v2 else "eth_ucy")
    else:
        assert meta["test_scene"] == scene and "eth_ucy" in meta["dataset"]
    assert cfg.model.use_codes == (ablation != "wo_code")
    assert cfg.ordering.enabled == (ablation != "wo_clu")
    if v2 and ablation == "wo_clu":
        assert cfg.ordering.shuffle  # the paper's w/o clustering: arbitrary order, not a spatial sort
    assert cfg.obstacles.enabled


@pytest.mark.parametrize("path", CHECKPOINTS, ids=[p.stem for p in CHECKPOINTS])
def test_every_checkpoint_loads_and_runs(path: Path) -> None:
    predictor = TwoPassPredictor.load(path)
    hist, _ = walking_scene(7, seed=12, gap_prob=0.3)
    window = fixture.synthetic_subset(2)[1]  # one with a map
    nodes = ObstacleNodes(window.grid, predictor.config.obstacles)
    for pred in (predictor.predict(hist), predictor.predict(window.history, nodes)):
        ok = pred.predicted
        assert ok.any() and np.isfinite(pred.paths[:, :, ok]).all()
        assert pred.paths.shape[:2] == (predictor.num_modes, predictor.config.model.t_pred)
        np.testing.assert_allclose(pred.probabilities[:, ok].sum(axis=0), 1.0, atol=1e-6)


def test_the_node_default_model_path_resolves() -> None:
    from stgnit_ros.core.service import PredictionService, ServiceConfig

    config = ServiceConfig()
    assert config.model_path == ""  # the default: the shipped weights
    path = config.resolved_model_path()
    assert path == default_model_path() == weights_dir() / "stgnit_all.pt"
    assert path.is_file()
    service = PredictionService.from_config(config, log=lambda *_: None)
    assert service.predictor.num_modes >= config.num_modes


@pytest.fixture(scope="module")
def stored() -> dict:
    if not fixture.FIGURES.exists():
        pytest.fail(f"{fixture.FIGURES} is missing: {RERUN}")
    data = json.loads(fixture.FIGURES.read_text())["checkpoints"]
    assert set(data) == {p.name for p in CHECKPOINTS}, f"the stored figures are not those of the shipped checkpoints: {RERUN}"
    for path in CHECKPOINTS:
        assert data[path.name]["sha256"] == fixture.sha256(path), f"{path.name} changed (weights retrained?): {RERUN}"
    return data


def _check(stored: dict, subset_name: str, subset: list, backend: str = "torch") -> None:
    for path in CHECKPOINTS:
        want = stored[path.name].get(subset_name)
        assert want is not None, f"{path.name}: no stored '{subset_name}' figures: {RERUN}"
        got = fixture.figures(TwoPassPredictor.load(path, backend=backend), subset)
        assert got["n"] == want["n"], path.name
        for key in ("min_ade_3", "ade_1"):
            assert abs(got[key] - want[key]) <= 1e-4, f"{path.name} {subset_name} {key} ({backend}): {got[key]:.6f} vs {want[key]:.6f}"


def test_synthetic_subset_reproduces_the_stored_figures(stored: dict) -> None:
    _check(stored, "synthetic", fixture.synthetic_subset())


def test_eth_ucy_subset_reproduces_the_stored_figures(stored: dict) -> None:
    root = shared_data_root()
    if not fixture.has_eth_ucy(root):
        pytest.skip(f"ETH/UCY data not found under {root} (set STGNIT_DATA_ROOT or provide ../shared/data)")
    _check(stored, "eth_ucy", fixture.eth_ucy_subset(root))


EXPORT = "rerun `.venv/bin/stgnit-export --all` after changing the weights (and commit stgnit_ros/weights/*.onnx*)"


@pytest.mark.parametrize("path", CHECKPOINTS, ids=[p.stem for p in CHECKPOINTS])
def test_each_checkpoint_ships_its_onnx_export(path: Path) -> None:
    """The node's default backend runs the exported graphs: each checkpoint has them, exported from these weights,
    and ONNX Runtime predicts what torch predicts (1e-5 m, 1e-5 in probability), with and without a map."""
    files = onnx_paths(path)
    assert all(p.is_file() for p in files.values()), f"{path.name}: exported files missing: {EXPORT}"
    meta = json.loads(files["config"].read_text())
    assert meta["checkpoint_sha256"] == sha256(path), f"{path.name} changed since its export: {EXPORT}"
    torch_pred, onnx_pred = TwoPassPredictor.load(path), TwoPassPredictor.load(path, backend="onnxruntime")
    assert onnx_pred.config == torch_pred.config
    hist, _ = walking_scene(9, seed=12, gap_prob=0.3)
    window = fixture.synthetic_subset(2)[1]  # one with a map
    nodes = ObstacleNodes(window.grid, torch_pred.config.obstacles)
    for args in ((hist,), (window.history, nodes)):
        a, b = torch_pred.predict(*args), onnx_pred.predict(*args)
        np.testing.assert_allclose(a.paths, b.paths, atol=1e-5, rtol=0)
        np.testing.assert_allclose(a.probabilities, b.probabilities, atol=1e-5, rtol=0)


def test_synthetic_subset_reproduces_the_stored_figures_with_onnx_runtime(stored: dict) -> None:
    _check(stored, "synthetic", fixture.synthetic_subset(), backend="onnxruntime")
