"""Walkers heading at a wall / a column in a map given to the predictor (``stgnit-scenarios``).

The figures it protects (README "Obstacles", docs/results/scenarios.json): with the shipped
default model and its stop layer the share of predicted points at or beyond the wall is well
below constant velocity's and no more than the first pass's. That the network itself bends
around the obstacles (its second pass without the stop layer) is asserted too, as a strict
expected failure until the accuracy work delivers it.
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


@pytest.fixture(scope="module")
def shipped_shares(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, float]]:
    """``stgnit-scenarios --seeds 10`` with the shipped default model: 10 wall and 10 column scenes (run once)."""
    out = tmp_path_factory.mktemp("scenarios") / "scenarios.json"
    main(["--seeds", "10", "--out", str(out)])
    return json.loads(out.read_text())["shares"]


def test_stop_layer_keeps_the_shipped_models_points_out_of_the_obstacles(shipped_shares) -> None:
    """The published pipeline (second pass and the stop layer of core/stopping.py): fewer points beyond the obstacle
    than constant velocity, and no more than the first pass. Catches the stop layer switched off or not stopping at
    the obstacle (the network's own share on the wall, 0.48, is above half of constant velocity's 0.56)."""
    wall, column = shipped_shares["wall"], shipped_shares["column"]
    assert wall["stgnit"] < 0.5 * wall["cvm"]
    assert wall["stgnit"] <= wall["stgnit_first_pass"]
    assert column["stgnit"] < column["cvm"]
    assert len(scenarios(2)) == 4


@pytest.mark.xfail(strict=True, reason=(
    "accuracy work: the shipped network's own second pass (no stop layer) still walks through the wall "
    "(0.479 of its points beyond it against constant velocity's 0.5625, bound 0.281) and on the column is worse "
    "than its first pass (0.1035 against 0.0993); strict, so a network that bends passes and this marker must go"))
def test_shipped_model_bends_around_the_wall_not_through_it(shipped_shares) -> None:
    """The network itself (``stgnit_learned``: the second pass with obstacle nodes, no stop layer) bends around the
    obstacles: well under constant velocity's share beyond the wall, and its second pass lowers the share against its
    first pass on both scenes. Catches a network that keeps walking straight through (today's weights do)."""
    wall, column = shipped_shares["wall"], shipped_shares["column"]
    assert wall["stgnit_learned"] < 0.5 * wall["cvm"]
    assert wall["stgnit_learned"] <= wall["stgnit_first_pass"]
    assert column["stgnit_learned"] < column["cvm"]
    assert column["stgnit_learned"] <= column["stgnit_first_pass"]
