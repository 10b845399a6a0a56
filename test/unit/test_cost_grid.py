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


def scatter_max_grid(xy: np.ndarray, cost: np.ndarray, radius: np.ndarray, resolution: float, size_m: float):
    """The grid by its definition, written as plainly as possible: every point's disc of cells, one unbuffered
    scatter-max (``np.maximum.at``) over all of them. Returns ``(values [H, W] int8, origin [2])``."""
    from stgnit_ros.core.cost_grid import _disc

    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    use = (cost > 0) & np.isfinite(xy).all(axis=1)
    xy, cost, radius = xy[use], cost[use], radius[use]
    if not len(xy):
        return np.zeros((1, 1), dtype=np.int8), np.zeros(2)
    reach = float(radius.max()) + resolution
    lo, hi = xy.min(axis=0) - reach, xy.max(axis=0) + reach
    centre = (lo + hi) / 2
    wide = hi - lo > size_m
    centre[wide] = np.median(xy[:, wide], axis=0)
    half = np.minimum((hi - lo) / 2, size_m / 2)
    origin = np.floor((centre - half) / resolution) * resolution
    w, h = (int(v) for v in np.maximum(np.ceil((centre + half - origin) / resolution).astype(np.int64), 1))
    flat = np.zeros(w * h)
    cell = np.floor((xy - origin) / resolution).astype(np.int64)
    for r in np.unique(radius).tolist():
        rows = np.flatnonzero(radius == r)
        offsets = _disc(r / resolution + 1e-6)
        c = (cell[rows, None, :] + offsets[None]).reshape(-1, 2)
        v = np.repeat(cost[rows], len(offsets))
        inside = (c[:, 0] >= 0) & (c[:, 0] < w) & (c[:, 1] >= 0) & (c[:, 1] < h)
        np.maximum.at(flat, c[inside, 1] * w + c[inside, 0], v[inside])
    return np.clip(np.round(flat), 0, 100).astype(np.int8).reshape(h, w), origin


def test_the_grid_equals_the_plain_scatter_max_on_random_points() -> None:
    """Catches, against the definition on random inputs (empty ones, zero and NaN costs, NaN and far points outside a
    capped grid, costs above 100 and halves, several radii, radius 0, fine and coarse cells): a cell that keeps a
    smaller cost than the largest reaching it (the per-cell reduction or an offset's assignment losing a point), a
    value rounded or clipped otherwise than the plain grid's, a disc cut at the grid's edge or
    wrapped into the next row (the padding), a point outside the grid whose disc reaches in but is left out."""
    rng = np.random.default_rng(23)
    for case in range(300):
        n = int(rng.integers(0, 250)) if case else 0
        xy = rng.normal(0.0, float(rng.choice([0.5, 4.0, 30.0])), (n, 2))
        if n and case % 4 == 0:
            xy[rng.integers(0, n, 2)] = [5e3, -5e3]  # far outliers: the grid is capped around the median
        if n and case % 7 == 0:
            xy[rng.integers(0, n)] = np.nan
        cost = np.where(rng.random(n) < 0.2, 0.0, rng.random(n) * 98.0)
        if n and case % 9 == 0:
            cost[rng.integers(0, n)] = np.nan
        if n and case % 11 == 0:  # above the 0 .. 100 of the contract: clipped
            cost[rng.integers(0, n, 2)] = [150.0, np.inf]
        if n and case % 13 == 0:  # halves: rounded to even, as np.round does
            cost[rng.integers(0, n, 3)] = [0.5, 1.5, 50.5]
        radius = rng.choice([0.0, 0.3, 0.35, 0.8], n)
        resolution = float(rng.choice([0.05, 0.1, 0.25]))
        size_m = float(rng.choice([3.0, 30.0, 200.0]))
        grid = cost_grid(xy, cost, radius, resolution, size_m)
        values, origin = scatter_max_grid(xy, cost, radius, resolution, size_m)
        assert grid.values.dtype == values.dtype and grid.values.shape == values.shape, case
        assert np.array_equal(grid.values, values), case
        assert np.array_equal(grid.origin, origin), case
    assert cost_grid(np.zeros((0, 2)), np.zeros(0), np.zeros(0), 0.1, 30.0).values.shape == (1, 1)
