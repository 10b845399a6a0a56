"""scripts/average_weights.py: the mean of checkpoints' weights, a checkpoint the predictor loads."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import torch

from stgnit_ros.config import ModelConfig
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.weights import weights_dir
from test.conftest import REPO


def _module():
    spec = importlib.util.spec_from_file_location("average_weights", REPO / "scripts" / "average_weights.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_average_is_the_mean_of_the_weights_and_loads(tmp_path: Path) -> None:
    avg = _module()
    inputs = [weights_dir() / "stgnit_hotel.pt", weights_dir() / "stgnit_univ.pt"]
    out = tmp_path / "mean.pt"
    assert avg.main([str(out), *map(str, inputs)]) == 0
    a, b = (torch.load(p, weights_only=False) for p in inputs)
    mean = torch.load(out, weights_only=False)
    assert mean["config"] == a["config"]
    assert mean["meta"]["averaged"] == [str(p) for p in inputs]
    assert mean["meta"]["test_scene"] == a["meta"]["test_scene"]
    changed = 0
    for key, value in a["state_dict"].items():
        expected = (value.double() + b["state_dict"][key].double()) / 2
        torch.testing.assert_close(mean["state_dict"][key], expected.to(value.dtype), rtol=0, atol=1e-7)
        changed += not torch.equal(mean["state_dict"][key], value)
    assert changed > 0.9 * len(a["state_dict"])
    # One input gives that input back, bit for bit.
    one = avg.average_checkpoints([inputs[0]])
    assert all(torch.equal(one["state_dict"][k], v) for k, v in a["state_dict"].items())
    predictor = TwoPassPredictor.load(out)
    assert predictor.num_modes == a["config"]["model"]["num_modes"]


def test_checkpoints_of_other_architectures_are_refused(tmp_path: Path) -> None:
    avg = _module()
    src = torch.load(weights_dir() / "stgnit_hotel.pt", weights_only=False)
    other = dict(src, config=dict(src["config"], model=dict(src["config"]["model"], gru_hidden=32)))
    torch.save(other, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="another model config"):
        avg.average_checkpoints([weights_dir() / "stgnit_hotel.pt", tmp_path / "other.pt"])
    with pytest.raises(ValueError, match="no checkpoints"):
        avg.average_checkpoints([])


def test_a_checkpoint_written_before_an_option_existed_averages_with_one_that_has_its_default(tmp_path: Path) -> None:
    """Older checkpoints have no ``obstacle_loss_*`` keys (added later, default off); a later checkpoint of
    the same network has them at their defaults: the same model config, so they average. Set to another value,
    the key still makes the configs differ. (The old checkpoint is the shipped one with those keys removed.)"""
    avg = _module()
    src = torch.load(weights_dir() / "stgnit_hotel.pt", weights_only=False)
    old_model = {k: v for k, v in src["config"]["model"].items() if not k.startswith("obstacle_loss")}
    torch.save(dict(src, config=dict(src["config"], model=old_model)), tmp_path / "old.pt")
    defaults = ModelConfig()
    newer = dict(old_model, obstacle_loss_weight=defaults.obstacle_loss_weight,
                 obstacle_loss_radius=defaults.obstacle_loss_radius, obstacle_loss_substeps=defaults.obstacle_loss_substeps)
    torch.save(dict(src, config=dict(src["config"], model=newer)), tmp_path / "newer.pt")
    mean = avg.average_checkpoints([tmp_path / "old.pt", tmp_path / "newer.pt"])
    assert all(torch.equal(mean["state_dict"][k], v) for k, v in src["state_dict"].items())
    weighted = dict(newer, obstacle_loss_weight=1.0)
    torch.save(dict(src, config=dict(src["config"], model=weighted)), tmp_path / "weighted.pt")
    with pytest.raises(ValueError, match="another model config"):
        avg.average_checkpoints([tmp_path / "old.pt", tmp_path / "weighted.pt"])
