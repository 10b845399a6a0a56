"""One name per setting across the node's config and the model's, and the node's values over a checkpoint's reported.

The obstacle settings carry the node's names in the model's config (``obstacle_distance``, ``max_obstacle_nodes``);
configs and checkpoints written with the old keys (``od``, ``max_nodes``, the dropped ``occupied_threshold``) load
with the same values. Where a node parameter sets a checkpoint's setting (``core/overrides.py``), the node's value
is used and the difference is logged, never silent.
"""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path

import pytest
import torch

from stgnit_ros.config import ObstacleConfig, StgnitConfig
from stgnit_ros.core.overrides import NODE_OVER_CHECKPOINT, differences, effective_config
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.core.service import PredictionService, ServiceConfig
from stgnit_ros.weights import weights_dir
from test.conftest import LogRecorder


def test_old_obstacle_keys_load_under_the_new_names() -> None:
    """Catches a config or checkpoint with ``od`` / ``max_nodes`` / ``occupied_threshold`` no longer loading (or
    loading other values), and two names of one setting with different values passing silently."""
    cfg = StgnitConfig.from_dict({"obstacles": {"enabled": True, "od": 1.3, "max_nodes": 7, "cell_size": 0.2,
                                                "occupied_threshold": 50}})
    assert cfg.obstacles == ObstacleConfig(enabled=True, obstacle_distance=1.3, max_obstacle_nodes=7, cell_size=0.2)
    same = StgnitConfig.from_dict({"obstacles": {"od": 1.3, "obstacle_distance": 1.3}})
    assert same.obstacles.obstacle_distance == 1.3
    with pytest.raises(ValueError, match="od = 1.3 and obstacle_distance = 0.5"):
        StgnitConfig.from_dict({"obstacles": {"od": 1.3, "obstacle_distance": 0.5}})
    assert "occupied_threshold" not in {f.name for f in fields(ObstacleConfig)}  # the node's setting alone


@pytest.mark.parametrize("path", sorted(weights_dir().glob("*.pt")), ids=lambda p: p.stem)
def test_shipped_checkpoints_keep_their_obstacle_values(path: Path) -> None:
    """Catches the rename changing what a shipped checkpoint runs with: its stored (old-key) values arrive under the
    new names."""
    stored = torch.load(path, map_location="cpu", weights_only=False)["config"]["obstacles"]
    got = StgnitConfig.from_dict(torch.load(path, map_location="cpu", weights_only=False)["config"], checkpoint=True).obstacles
    assert got.obstacle_distance == stored.get("od", stored.get("obstacle_distance"))
    assert got.max_obstacle_nodes == stored.get("max_nodes", stored.get("max_obstacle_nodes"))
    assert got.enabled == stored["enabled"] and got.cell_size == stored["cell_size"]


def test_every_node_setting_over_the_checkpoint_names_a_model_field() -> None:
    """Catches a mapping entry that names no ``ServiceConfig`` field or no field of the checkpoint's config."""
    node = {f.name for f in fields(ServiceConfig)}
    for name, (section, key) in NODE_OVER_CHECKPOINT.items():
        assert name in node
        assert key in {f.name for f in fields(type(getattr(StgnitConfig(), section)))}


def test_the_node_values_win_and_each_difference_is_named() -> None:
    """Catches a node value not reaching the predictor's config, or a difference from the checkpoint not reported."""
    trained = replace(StgnitConfig(), ordering=replace(StgnitConfig().ordering, enabled=False))
    node = ServiceConfig(obstacle_distance=1.5, edge_radius=0.0, obstacle_edge_radius=0.0, edge_radius_min_tracks=0,
                         smooth_history=False)
    eff = effective_config(node, trained)
    assert eff.ordering.enabled is True and eff.obstacles.obstacle_distance == 1.5 and eff.model.edge_radius is None
    assert eff.ordering.ad == trained.ordering.ad and eff.obstacles.cell_size == trained.obstacles.cell_size
    assert differences(node, trained) == {"use_clustering": (True, False), "obstacle_distance": (1.5, 0.8)}
    assert differences(replace(node, use_clustering=False, obstacle_distance=0.8), trained) == {}
    smoothed = replace(node, smooth_history=True)  # the node's default over a checkpoint without it
    assert effective_config(smoothed, trained).model.smooth_history is True
    assert differences(smoothed, trained)["smooth_history"] == (True, False)


def test_the_service_logs_where_node_parameters_override_the_checkpoint(small_checkpoint: Path) -> None:
    """Catches a checkpoint trained without clustering silently run with it (and a reconfigured distance not naming
    the checkpoint's value): each difference is logged at start and on reconfigure."""
    predictor = TwoPassPredictor.load(small_checkpoint, backend="torch")
    predictor.config = replace(predictor.config, ordering=replace(predictor.config.ordering, enabled=False))
    log = LogRecorder()
    service = PredictionService(ServiceConfig(model_path=str(small_checkpoint)), predictor, log=log)
    (line,) = log.infos("node parameters over the checkpoint's settings")
    assert "use_clustering True (checkpoint ordering.enabled False)" in line
    assert "edge_radius 4.0 (checkpoint model.edge_radius None)" in line
    assert service.predictor.config.ordering.enabled is True
    service.reconfigure({"obstacle_distance": 1.5})
    assert any("obstacle_distance 0.8 -> 1.5 (checkpoint obstacles.obstacle_distance 0.8)" in t for t in log.infos("reconfigured"))
    fresh = TwoPassPredictor.load(small_checkpoint, backend="torch")
    fresh.config = replace(fresh.config, ordering=replace(fresh.config.ordering, enabled=False))
    quiet = LogRecorder()
    same = replace(ServiceConfig(model_path=str(small_checkpoint)), use_clustering=False, edge_radius=0.0,
                   obstacle_edge_radius=0.0, edge_radius_min_tracks=0, smooth_history=False)
    PredictionService(same, fresh, log=quiet)
    assert not quiet.infos("over the checkpoint")
