"""The graded predicted-cost grid (``core/cost_grid.py``): cost by mode probability and time ahead, extent, bounds."""

from __future__ import annotations

import dataclasses

import numpy as np

from stgnit_ros.core.cost_grid import MAX_GRADED_VALUE, cost_grid, point_costs, tick_cost_grid
from stgnit_ros.core.service import ServiceConfig, TickResult


def result(paths: np.ndarray, prob: np.ndarray, fallback: np.ndarray | None = None, radius: float = 0.0) -> TickResult:
    k, _, p, _ = paths.shape
    fb = np.zeros((12, 0, 2)) if fallback is None else fallback[:, None, :]
    n_fb = fb.shape[1]
    return TickResult(
        stamp_ns=0, frame_id="map", ids=np.arange(p), namespaces=np.array(["a"] * p, dtype=object), paths=paths,
        incomplete=np.zeros(p, bool), scene_ids=np.arange(p), scene_namespaces=np.array(["a"] * p, dtype=object),
        history=np.zeros((8, p, 2)), predicted=np.ones(p, bool), obstacles=np.zeros((0, 2)), first_pass_only=True,
        withdrawn_ids=np.zeros(0, dtype=np.int64), probabilities=prob, ranked=True,
        fallback_ids=np.arange(100, 100 + n_fb), fallback_namespaces=np.array(["a"] * n_fb, dtype=object), fallback_paths=fb,
        fallback_kind=np.array(["stationary"] * n_fb, dtype=object), fallback_radius=np.full(n_fb, radius),
    )


def test_cost_falls_with_time_ahead_and_mode_probability() -> None:
    """Catches: cost not graded (a far, unlikely mode as costly as the next position of the likely one)."""
    c = point_costs(np.array([0.4, 1.2, 2.4, 2.8]), np.array([1.0, 1.0, 1.0, 1.0]), horizon_s=2.4, decay_s=1.2, max_value=98)
    assert c[0] > c[1] > c[2] > 0 and c[3] == 0  # beyond the horizon: nothing
    np.testing.assert_allclose(c[:3], 98 * np.exp(-np.array([0.4, 1.2, 2.4]) / 1.2))
    assert point_costs(np.array([0.4]), np.array([0.2]), 2.4, 1.2, 98)[0] < point_costs(np.array([0.4]), np.array([0.8]), 2.4, 1.2, 98)[0]


def test_a_tick_grid_holds_every_mode_by_probability_and_stays_below_inscribed() -> None:
    """Catches: only mode 0 in the grid, values reaching Nav2's inscribed (99) or lethal (100), the person's radius
    not applied, a grid that does not cover the positions."""
    t = np.arange(1, 13) * 0.4
    likely = np.stack([t, np.zeros(12)], axis=1)  # mode 0 walks +x
    unlikely = np.stack([np.zeros(12), t], axis=1)  # mode 1 walks +y
    paths = np.stack([likely, unlikely])[:, :, None, :]  # [2, 12, 1, 2]
    config = dataclasses.replace(ServiceConfig(), cost_grid_horizon_s=2.4, cost_grid_decay_s=1.2, cost_grid_radius_m=0.3)
    grid = tick_cost_grid(result(paths, np.array([[0.8], [0.2]])), config)
    assert grid.values.max() <= MAX_GRADED_VALUE and grid.values.min() >= 0
    near_likely, near_unlikely = grid.cost_at(np.array([[0.4, 0.0], [0.0, 0.4]]))
    assert near_likely > near_unlikely > 0
    assert near_likely == round(98 * 0.8 * np.exp(-0.4 / 1.2))
    assert grid.cost_at(np.array([[0.4, 0.25]]))[0] > 0 and grid.cost_at(np.array([[0.4, 0.45]]))[0] == 0  # radius 0.3
    assert grid.cost_at(np.array([[3.2, 0.0]]))[0] == 0  # 3.2 s ahead: beyond cost_grid_horizon_s
    assert (grid.cost_at(likely[:6]) > 0).all() and (grid.cost_at(unlikely[:6]) > 0).all()


def test_stationary_fallbacks_cover_their_radius_and_nobody_gives_a_free_cell() -> None:
    """Catches: a stationary fallback drawn as a point (its radius says where the person may be)."""
    still = np.tile([[5.0, 5.0]], (12, 1))
    grid = tick_cost_grid(result(np.zeros((1, 12, 0, 2)), np.zeros((1, 0)), fallback=still, radius=0.8), ServiceConfig())
    assert grid.cost_at(np.array([[5.75, 5.0]]))[0] > 0 and grid.cost_at(np.array([[5.95, 5.0]]))[0] == 0
    empty = tick_cost_grid(result(np.zeros((1, 12, 0, 2)), np.zeros((1, 0))), ServiceConfig())
    assert empty.values.shape == (1, 1) and empty.values.max() == 0


def test_the_grid_is_capped_in_size_and_aligned_to_its_resolution() -> None:
    """Catches: a grid that grows with an outlier's distance (memory, a StaticLayer resize each tick)."""
    xy = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, -0.5], [1000.0, 0.0]])  # a crowd and an outlier 1 km away
    grid = cost_grid(xy, np.full(4, 50.0), np.full(4, 0.3), 0.1, 30.0)
    assert grid.values.shape[1] <= 301 and grid.values.shape[0] <= 301
    np.testing.assert_allclose(np.round(grid.origin / 0.1) * 0.1, grid.origin, atol=1e-9)
    assert (grid.cost_at(xy[:3]) == 50).all()  # the window stays on the crowd
