"""Walkers heading at a wall / a column in a map given to the predictor (``stgnit-scenarios``).

The figures it protects (README "Obstacles", docs/results/scenarios.json): with the shipped
default model the share of predicted points at or beyond the wall is well below constant
velocity's, and the obstacle nodes of the second pass lower it against the first pass.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from stgnit_ros.core.baselines import cvm
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.learn.scenarios import blocked_shares, column_scene, scenarios, wall_scene
from stgnit_ros.tools.scenarios import main
from stgnit_ros.weights import default_model_path


def test_the_scenes_put_constant_velocity_through_the_obstacle():
    """The scenario is a real test: constant velocity walks through the wall and into the column."""
    for scene in (wall_scene(0), wall_scene(3)):
        pts = cvm(scene.history)
        assert 0.3 < scene.blocked(pts).mean() < 0.8  # part of the horizon beyond the wall
        assert not scene.blocked(scene.history).any()  # nobody starts beyond it
        assert scene.grid.contains_occupied(np.array([[3.15, 0.0]]))[0]
        assert not scene.grid.contains_occupied(np.array([[2.5, 0.0], [3.5, 0.0]])).any()
    col = column_scene(0)
    assert col.blocked(cvm(col.history)).mean() > 0.05
    assert col.grid.contains_occupied(np.array([[3.0, 0.0]]))[0]


def test_blocked_share_counts_every_mode_and_step():
    scene = wall_scene(1)
    predictor = TwoPassPredictor.load(default_model_path())
    shares = blocked_shares(predictor, [scene])["wall"]
    pred = predictor.predict_many([scene.history], None, use_obstacles=False)[0]
    pts = pred.paths[:, :, pred.predicted].reshape(-1, 2)
    assert shares["stgnit_first_pass"] == pytest.approx(scene.blocked(pts).mean())
    assert shares["cvm"] == pytest.approx(scene.blocked(cvm(scene.history)).mean())
    assert shares["obstacle_nodes"] > 0  # the first pass comes near the wall: obstacle nodes are chosen


def test_shipped_model_bends_around_the_wall_not_through_it(tmp_path):
    """Shipped default model, 10 wall and 10 column scenes: fewer points beyond the obstacle than
    constant velocity, and the obstacle nodes lower the share against the first pass."""
    out = tmp_path / "scenarios.json"
    main(["--seeds", "10", "--out", str(out)])
    shares = json.loads(out.read_text())["shares"]
    wall, column = shares["wall"], shares["column"]
    assert wall["stgnit"] < 0.5 * wall["cvm"]
    assert wall["stgnit"] <= wall["stgnit_first_pass"]
    assert column["stgnit"] < column["cvm"]
    assert len(scenarios(2)) == 4
