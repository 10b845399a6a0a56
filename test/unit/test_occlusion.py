"""The sensor model on hand-computed geometry, the random removal and the history counts."""

from __future__ import annotations

import numpy as np
import pytest

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.data.line_of_sight import Sensor, blocked_by_map, blocked_by_pedestrians, edge_sensor, sensor_visibility
from stgnit_ros.data.occlusion import OcclusionConfig, history_stats, occlude, random_removal


def _one_step(*points: tuple[float, float]) -> np.ndarray:
    return np.array([points], dtype=np.float64)  # [1, P, 2]


def test_directly_behind_is_hidden_beside_is_not():
    # sensor at the origin; A at 2 m, B right behind A, C beside (its line of sight passes 0.485 m from A)
    pos = _one_step((2.0, 0.0), (4.0, 0.0), (4.0, 1.0))
    for rays in (1, 5):
        vis = sensor_visibility(pos, Sensor(), 0.25, None, n_rays=rays, min_visible_share=0.4)
        assert vis.visible[0].tolist() == [True, False, True]
        assert vis.blocked_by_peds[0].tolist() == [False, True, False]


def test_partly_hidden_needs_enough_clear_rays():
    # A at (2, 0) blocks rays to points at lateral height y where 2|y|/|q| < 0.25.
    # Target at (4, 0.35): of the rays at offsets -0.2..0.2 only +0.2 clears A (1 of 5 clear) -> hidden.
    # Target at (4, 0.45): offsets +0.1 and +0.2 clear (2 of 5) -> visible at a 0.4 share, hidden at 0.6.
    low = blocked_by_pedestrians(_one_step((2.0, 0.0), (4.0, 0.35)), np.zeros(2), 0.25, n_rays=5)
    assert low[0, 1].tolist() == [True, True, True, True, False]
    high = blocked_by_pedestrians(_one_step((2.0, 0.0), (4.0, 0.45)), np.zeros(2), 0.25, n_rays=5)
    assert high[0, 1].tolist() == [True, True, True, False, False]
    assert not low[0, 0].any() and not high[0, 0].any()  # the closer one is never blocked by the farther one
    pos = _one_step((2.0, 0.0), (4.0, 0.45))
    assert sensor_visibility(pos, Sensor(), 0.25, None, n_rays=5, min_visible_share=0.4).visible[0, 1]
    assert not sensor_visibility(pos, Sensor(), 0.25, None, n_rays=5, min_visible_share=0.6).visible[0, 1]


def _wall_grid() -> OccupancyMap:
    # 10 m x 10 m at 0.1 m from (-5, -5); a one-cell wall at x in [3.0, 3.1), y in [-1, 1)
    occ = np.zeros((100, 100), dtype=bool)
    occ[40:60, 80] = True
    return OccupancyMap(occ, 0.1, np.array([-5.0, -5.0]))


def test_wall_hides_what_is_behind_it():
    grid = _wall_grid()
    # behind the wall; in front of it; behind but seen above its end (ray at x = 3 passes y = 1.8)
    pos = _one_step((4.5, 0.0), (2.0, 0.0), (4.5, 2.7))
    blocked = blocked_by_map(pos, np.zeros(2), grid, radius=0.25, n_rays=1)
    assert blocked[0, :, 0].tolist() == [True, False, False]
    vis = sensor_visibility(pos, Sensor(), 0.25, grid, n_rays=5)
    assert vis.visible[0].tolist() == [False, True, True]
    assert vis.blocked_by_map[0].tolist() == [True, False, False]


def test_target_next_to_a_wall_is_not_hidden_by_it():
    grid = _wall_grid()
    # standing right in front of the wall: the ray stops at the pedestrian's own disc
    pos = _one_step((2.9, 0.0))
    assert sensor_visibility(pos, Sensor(), 0.25, grid, n_rays=5).visible[0, 0]


def test_sensor_inside_an_obstacle_is_an_error():
    with pytest.raises(ValueError, match="occupied map cell"):
        blocked_by_map(_one_step((5.0, 0.0)), np.array([3.05, 0.05]), _wall_grid())


def test_range_and_field_of_view():
    pos = _one_step((5.0, 0.0), (-3.0, 0.0), (25.0, 0.0), (3.0, 2.9), (3.0, 3.1))
    vis = sensor_visibility(pos, Sensor(range_m=20.0, fov_deg=90.0), 0.25, None)
    # +-45 degrees: (3, 2.9) is inside, (3, 3.1) outside; (-3, 0) behind; (25, 0) beyond range
    assert vis.visible[0].tolist() == [True, False, False, True, False]
    assert vis.out_of_fov[0].tolist() == [False, True, False, False, True]
    assert vis.out_of_range[0].tolist() == [False, False, True, False, False]


def test_sensor_pose_and_yaw():
    # the same geometry as the first test, rotated by 90 degrees and shifted
    pos = _one_step((1.0, 3.0), (1.0, 5.0), (0.0, 5.0))
    vis = sensor_visibility(pos, Sensor(x=1.0, y=1.0, yaw=np.pi / 2, fov_deg=120.0), 0.25, None)
    assert vis.visible[0].tolist() == [True, False, True]


def _naive_blocked(positions: np.ndarray, radius: float) -> np.ndarray:
    """Centre-ray blocking, one pair at a time (the definition, for comparison)."""
    out = np.zeros(positions.shape[:2], dtype=bool)
    for s in range(positions.shape[0]):
        for i in range(positions.shape[1]):
            t = positions[s, i]
            if not np.isfinite(t).all():
                continue
            for j in range(positions.shape[1]):
                c = positions[s, j]
                if j == i or not np.isfinite(c).all() or np.linalg.norm(c) >= np.linalg.norm(t):
                    continue
                u = np.clip(c @ t / (t @ t), 0.0, 1.0)
                if np.linalg.norm(c - u * t) < radius:
                    out[s, i] = True
    return out


def test_vectorised_blocking_matches_the_pairwise_definition():
    rng = np.random.default_rng(3)
    pos = rng.uniform(-6, 6, (40, 15, 2))
    pos[rng.random((40, 15)) < 0.3] = np.nan
    fast = blocked_by_pedestrians(pos, np.zeros(2), 0.25, n_rays=1)[..., 0]
    assert np.array_equal(fast, _naive_blocked(pos, 0.25))
    assert 0 < fast.sum() < np.isfinite(pos[..., 0]).sum()


def test_occlude_keeps_ground_truth_and_removes_only_hidden():
    rng = np.random.default_rng(0)
    gt = rng.uniform(-8, 8, (30, 12, 2))
    gt[rng.random((30, 12)) < 0.2] = np.nan
    before = gt.copy()
    res = occlude(gt, OcclusionConfig(sensor=Sensor(range_m=9.0), drop_share=0.1, seed=5), _wall_grid())
    assert np.array_equal(gt, before, equal_nan=True)
    kept = np.isfinite(res.tracks[..., 0])
    assert np.array_equal(res.tracks[kept], gt[kept])
    assert not (kept & ~res.visibility.visible).any()
    assert not (kept & res.dropped).any()
    assert res.counts["observations_tracks"] == kept.sum()
    assert res.counts["observations_gt"] == res.counts["observations_tracks"] + res.counts["hidden_total"] + res.counts["dropped_random"]
    assert res.removed.sum() == res.counts["hidden_total"] + res.counts["dropped_random"]


def test_random_removal_is_deterministic_and_only_removes_observations():
    obs = np.random.default_rng(1).random((200, 50)) < 0.7
    a = random_removal(obs, 0.2, seed=7)
    assert np.array_equal(a, random_removal(obs, 0.2, seed=7))
    assert not np.array_equal(a, random_removal(obs, 0.2, seed=8))
    assert not (a & ~obs).any()
    assert 0.17 < a.sum() / obs.sum() < 0.23
    assert not random_removal(obs, 0.0, seed=7).any()


def test_no_sensor_and_no_drop_keeps_everything():
    gt = np.random.default_rng(2).normal(size=(10, 4, 2))
    res = occlude(gt, OcclusionConfig())
    assert np.array_equal(res.tracks, gt)
    assert res.counts["hidden_total"] == 0


def test_history_stats_counts_incomplete_windows():
    tracks = np.zeros((10, 3, 2))
    tracks[5, 1] = np.nan  # ped 1 unseen at step 5: the windows ending at 7, 8, 9 contain it
    tracks[:, 2] = np.nan
    tracks[7:, 2] = 1.0  # ped 2 appears at step 7: 3 observations only at t0 = 9
    stats = history_stats(tracks, t_obs=8, min_observed=3)
    # ped 0: 3 complete windows; ped 1: 3 incomplete; ped 2: one (t0 = 9), incomplete
    assert (stats.predicted, stats.incomplete) == (7, 4)
    assert stats.share == pytest.approx(4 / 7)
    assert history_stats(tracks[:5]).predicted == 0


def test_edge_sensor_avoids_the_side_behind_a_wall():
    # people all over a 10 m x 10 m square; a wall along y = 1.0 .. 1.1 hides the square from its low-y side
    rng = np.random.default_rng(4)
    pos = rng.uniform(0.0, 10.0, (50, 20, 2))
    occ = np.zeros((140, 140), dtype=bool)  # from (-2, -2) at 0.1 m
    occ[30, 20:120] = True
    grid = OccupancyMap(occ, 0.1, np.array([-2.0, -2.0]))
    free = edge_sensor(pos, None)
    assert free.position[1] < 0.1 and free.yaw == pytest.approx(np.pi / 2)  # no map: the first side (low y) wins
    sensor = edge_sensor(pos, grid)
    assert sensor.position[1] > 4.0  # another side
    centre = (np.nanmin(pos.reshape(-1, 2), axis=0) + np.nanmax(pos.reshape(-1, 2), axis=0)) / 2
    toward = centre - sensor.position
    assert np.isclose(np.arctan2(toward[1], toward[0]), sensor.yaw, atol=1e-3)  # the position is rounded to 1 mm


def test_config_validation():
    with pytest.raises(ValueError, match="drop_share"):
        OcclusionConfig(drop_share=1.0)
    with pytest.raises(ValueError, match="fov_deg"):
        Sensor(fov_deg=0.0)
    with pytest.raises(ValueError, match="range_m"):
        Sensor(range_m=-1.0)
