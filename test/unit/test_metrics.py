import numpy as np

from stgnit_ros.core.baselines import cvm, cvm_fan
from stgnit_ros.core.metrics import ErrorTally, min_ade_fde, share_in_obstacles
from stgnit_ros.core.obstacles import OccupancyMap


def test_min_ade_fde_hand_computed():
    truth = np.zeros((2, 1, 2))
    pred = np.zeros((2, 2, 1, 2))
    pred[0, :, 0] = [[3.0, 4.0], [3.0, 4.0]]  # ADE 5, FDE 5
    pred[1, :, 0] = [[0.0, 0.0], [0.0, 8.0]]  # ADE 4, FDE 8
    ade, fde = min_ade_fde(pred, truth)
    assert np.allclose(ade, [4.0]) and np.allclose(fde, [5.0])  # minimised separately
    a1, f1 = min_ade_fde(pred, truth, k=1)
    assert np.allclose(a1, [5.0]) and np.allclose(f1, [5.0])


def test_share_in_obstacles_and_tally():
    g = OccupancyMap(np.array([[True, False]]), 1.0, np.zeros(2))
    assert share_in_obstacles(g, np.array([[0.5, 0.5], [1.5, 0.5], [0.2, 0.2], [np.nan, 0]])) == 2 / 3
    t = ErrorTally()
    t.add(np.array([1.0, 3.0]), np.array([2.0, 4.0]), np.array([True, False]))
    assert t.ade == 2.0 and t.fde == 3.0 and t.n == 2 and t.n_incomplete == 1


def test_cvm_uses_last_two_observed_positions_across_gaps():
    h = np.full((8, 1, 2), np.nan)
    h[3, 0] = [0.0, 0.0]
    h[7, 0] = [4.0, 0.0]  # gap of 4 steps: 1 m/step
    p = cvm(h, t_pred=3)
    assert np.allclose(p[0, :, 0], [[5, 0], [6, 0], [7, 0]])
    fan = cvm_fan(h, np.pi / 2, t_pred=1)
    assert np.allclose(fan[:, 0, 0], [[5, 0], [4, 1], [4, -1]])


# --- baselines ------------------------------------------------------------------------------------------------------------


def test_cvm3_stop_equals_cvm3_without_a_map_and_stops_at_a_wall() -> None:
    """``cvm3_stop`` is CVM-3 on a scene without a map (and on a map the paths never reach), and CVM-3 through
    the predictor's stop layer where a map is in the way. Catches a stopped baseline that changes paths with no
    map, or that ignores the map."""
    from stgnit_ros.core.baselines import cvm_fan, stopped_paths
    from stgnit_ros.core.obstacles import OccupancyMap
    from test.conftest import walking_scene

    hist, _ = walking_scene(6, seed=1, gap_prob=0.2)
    fan = cvm_fan(hist, np.deg2rad(16.0))
    np.testing.assert_array_equal(stopped_paths(fan, hist, None), fan)
    far = np.zeros((20, 20), dtype=bool)
    far[5, 5] = True
    far_map = OccupancyMap(far, 0.1, np.array([500.0, 500.0]))
    np.testing.assert_array_equal(stopped_paths(fan, hist, far_map), fan)
    walker = np.stack([np.arange(8.0) * 0.5, np.zeros(8)], axis=-1)[:, None]  # 1.25 m/s towards +x
    wall = np.zeros((40, 200), dtype=bool)  # rows: y from -2 m, columns: x from -5 m; a wall at x = 6 m
    wall[:, 110:112] = True
    grid = OccupancyMap(wall, 0.1, np.array([-5.0, -2.0]))
    straight = cvm_fan(walker, np.deg2rad(16.0))
    got = stopped_paths(straight, walker, grid)
    assert got[0, -1, 0, 0] < 6.0 < straight[0, -1, 0, 0]  # stops before the wall
    np.testing.assert_array_equal(got[:, :2], straight[:, :2])  # untouched before it


def test_lscv_fits_the_last_four_observed_steps_from_the_fitted_t0_position() -> None:
    """LSCV: on a straight walker with jitter its path is far closer than two-point CV's; on an exact line with
    gaps it is exact; only the last 4 observed steps count (an old turn is forgotten); LSCV-3 is that path and
    two turned by +-theta about the fitted t0 position."""
    from stgnit_ros.core.baselines import cvm, lscv, lscv_fan

    t = np.arange(20.0)
    line = np.stack([0.48 * t, 0.05 * t], axis=-1)[:, None]
    hist, fut = line[:8].copy(), line[8:]
    hist[5] = np.nan
    np.testing.assert_allclose(lscv(hist)[0], fut, atol=1e-12)
    bent = hist.copy()
    bent[:3, 0] = [[-5.0, 3.0], [-4.0, 2.0], [-3.0, 1.0]]  # before the last 4 observed steps (t = 3, 4, 6, 7)
    np.testing.assert_allclose(lscv(bent)[0], fut, atol=1e-12)
    rng = np.random.default_rng(0)
    noisy = np.repeat(line[:8], 300, axis=1) + rng.normal(0, 0.05, (8, 300, 2))
    truth = np.repeat(fut, 300, axis=1)
    err_ls = np.linalg.norm(lscv(noisy)[0] - truth, axis=-1).mean()
    err_cv = np.linalg.norm(cvm(noisy)[0] - truth, axis=-1).mean()
    assert err_ls < 0.6 * err_cv
    fan = lscv_fan(hist, np.deg2rad(20.0))
    np.testing.assert_allclose(fan[0], fut, atol=1e-12)
    start = line[7, 0]
    for k, angle in ((1, 20.0), (2, -20.0)):
        d0, dk = fut[:, 0] - start, fan[k, :, 0] - start
        turned = np.degrees(np.arctan2(dk[:, 1], dk[:, 0]) - np.arctan2(d0[:, 1], d0[:, 0]))
        np.testing.assert_allclose(turned, angle, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(dk, axis=-1), np.linalg.norm(d0, axis=-1), atol=1e-12)


def test_jittered_condition_is_seeded_and_leaves_futures_and_gaps() -> None:
    """``p+jitter``: 5 cm noise on every observed history position, the same on every call (seeded by the window),
    different between windows, NaN gaps kept, futures untouched."""
    from stgnit_ros.data.eth_ucy import Window
    from stgnit_ros.learn.evaluation import JITTER_SIGMA, jittered
    from test.conftest import walking_scene

    hist, fut = walking_scene(40, seed=2, gap_prob=0.2)
    ones = np.ones(40, dtype=bool)
    w = Window(hist, fut, ones, ones, np.arange(40), 7, "rec", None)
    a, b = jittered(w), jittered(w)
    np.testing.assert_array_equal(a.history, b.history)
    np.testing.assert_array_equal(np.isnan(a.history), np.isnan(hist))
    np.testing.assert_array_equal(a.future, fut)
    noise = (a.history - hist)[np.isfinite(hist)]
    assert 0.8 * JITTER_SIGMA < noise.std() < 1.2 * JITTER_SIGMA
    other = jittered(Window(hist, fut, ones, ones, np.arange(40), 8, "rec", None))
    assert not np.allclose(other.history[np.isfinite(hist)], a.history[np.isfinite(hist)])
