"""PredictionService: buffers on the step grid, the condition, eviction, bad input, clock jumps, the map."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.service import (
    MAX_TRACK_ID,
    PredictionService,
    ServiceConfig,
    TickResult,
    TrackUpdate,
)
from test.conftest import LogRecorder

REPO = Path(__file__).resolve().parents[2]
STEP = 400_000_000
DELAY = 100_000_000
B0 = 1_000_000_000_000  # a step boundary
T0 = B0 + DELAY  # the tick that predicts the step ending at B0


def make_service(checkpoint: Path, **overrides) -> tuple[PredictionService, LogRecorder]:
    log = LogRecorder()
    return PredictionService.from_config(ServiceConfig(model_path=str(checkpoint), **overrides), log=log), log


def walker(track_id: int, t_ns: np.ndarray | int) -> np.ndarray:
    """Position of a test walker at ``t_ns`` ([..., 2]): straight lines, 1 m/s-ish, one per id."""
    t = (np.asarray(t_ns, dtype=np.float64) - B0) / 1e9
    return np.stack([0.8 * t + 2.0 * track_id, 0.3 * t * (track_id % 3 - 1) - track_id], axis=-1)


def observe(service: PredictionService, ids: list[int], stamp: int, receive: int | None = None, frame: str = "map") -> None:
    ids_arr = np.asarray(ids)
    positions = walker(ids_arr[:, None], stamp)[:, 0] if len(ids) else np.zeros((0, 2))
    service.ingest_tracks(TrackUpdate.observations(ids_arr, positions, stamp, frame), stamp if receive is None else receive)


def expected_history(detections: list[tuple[int, int, np.ndarray]], track_id: int, t0_end: int) -> np.ndarray:
    """Independent binning: ``[8, 2]``, the latest detection stamped inside each step, NaN if none."""
    hist = np.full((8, 2), np.nan)
    for j in range(8):
        hi = t0_end - (7 - j) * STEP
        inside = [(s, p) for s, i, p in detections if i == track_id and hi - STEP < s <= hi]
        if inside:
            hist[j] = max(inside, key=lambda sp: sp[0])[1]
    return hist


def column(result: TickResult, track_id: int) -> int:
    return int(np.flatnonzero(result.scene_ids == track_id)[0])


def test_config_defaults_match_predictor_yaml() -> None:
    assert ServiceConfig.from_params_file(REPO / "config" / "predictor.yaml") == ServiceConfig()


def test_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        ServiceConfig(rate_hz=20.0)
    with pytest.raises(ValueError, match="max_tracks"):
        ServiceConfig(max_tracks=0)
    with pytest.raises(ValueError, match="unknown parameters"):
        ServiceConfig.from_dict({"rate": 2.5})
    assert ServiceConfig(rate_hz=1.25).period_ns == 2 * STEP
    with pytest.raises(ValueError, match="track_namespaces"):
        ServiceConfig(track_namespaces=[])


def test_missing_model_and_too_many_modes_are_clear_errors(small_checkpoint: Path, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        PredictionService.from_config(ServiceConfig(model_path=str(tmp_path / "nope.pt")))
    with pytest.raises(ValueError, match="num_modes = 5"):
        PredictionService.from_config(ServiceConfig(model_path=str(small_checkpoint), num_modes=5))


@pytest.mark.parametrize("sampling", ["interpolate", "latest"])
@pytest.mark.parametrize("tracker_hz", [2.5, 10.0, 30.0])
def test_trackers_at_any_rate_fill_the_step_grid(small_checkpoint: Path, tracker_hz: float, sampling: str) -> None:
    """Detections at 2.5, 10 and 30 Hz from inside the step ending at B0: 'latest' bins them (the latest in each
    step); 'interpolate' gives the walker's positions at the step instants, the first one extrapolated from the
    detections just after it (within history_tolerance_s)."""
    service, _ = make_service(small_checkpoint, history_sampling=sampling)
    period = round(1e9 / tracker_hz)
    stamps = np.arange(B0 + period - STEP, B0 + 4 * STEP, period)  # starts inside the step that ends at B0
    detections = []
    ticks = [T0 + n * STEP for n in range(4)]
    results = []
    for s in stamps:
        receive = int(s) + 30_000_000  # 30 ms tracker latency (< tick_delay_s)
        while ticks and ticks[0] < receive:
            results.append(service.tick(ticks.pop(0)))
        observe(service, [1, 2], int(s), receive)
        detections += [(int(s), i, walker(i, int(s))) for i in (1, 2)]
    results += [service.tick(t) for t in ticks]
    early = sampling == "interpolate" and tracker_hz > 2.5  # the instant B0 - STEP is within 0.2 s of a detection
    assert [len(r.ids) for r in results] == ([0, 2, 2, 2] if early else [0, 0, 2, 2])  # observed at 3 steps
    for n, r in enumerate(results):
        assert r.stamp_ns == B0 + n * STEP
        for i in (1, 2):
            if sampling == "latest":
                np.testing.assert_array_equal(r.history[:, column(r, i)], expected_history(detections, i, r.stamp_ns))
            else:
                instants = r.stamp_ns - (7 - np.arange(8)) * STEP
                seen = instants >= int(stamps[0]) - ServiceConfig().history_tolerance_ns
                expect = np.where(seen[:, None], walker(i, instants), np.nan)
                np.testing.assert_allclose(r.history[:, column(r, i)], expect, atol=1e-9)
    assert results[-1].incomplete.all()  # 4 (5 with the early instant) of 8 steps seen
    assert service.dropped == {}


def test_condition_needs_t0_and_three_steps(small_checkpoint: Path) -> None:
    service, _ = make_service(small_checkpoint)
    # track 1: steps 0, 1, 2 observed; track 2: steps 0, 2 observed; track 3: steps 0, 1, 2 but not 3
    for n, ids in enumerate([[1, 2, 3], [1, 3], [1, 2, 3], [1, 2]]):
        observe(service, ids, B0 + n * STEP - 50_000_000)
        r = service.tick(T0 + n * STEP)
    assert r.ids.tolist() == [1, 2]  # 2 now has steps 0, 2, 3; 3 is not observed at t0
    assert sorted(r.scene_ids.tolist()) == [1, 2, 3]
    assert r.incomplete.tolist() == [True, True]
    hist2 = r.history[:, column(r, 2)]
    assert np.isnan(hist2[-3]).all() and np.isfinite(hist2[-4]).all()  # the gap at step 1
    assert service.health().tracks_waiting == 1


def test_stale_tracks_are_evicted(small_checkpoint: Path) -> None:
    service, _ = make_service(small_checkpoint)
    observe(service, [1, 2], B0)
    service.tick(T0)
    for n in range(1, 9):
        observe(service, [2], B0 + n * STEP)
        service.tick(T0 + n * STEP)
        assert len(service.buffers) == (2 if n < 8 else 1)  # 1 was last seen at B0: gone 3.2 s later
    assert service.skipped["stale_track"] == 1


def test_max_tracks_keeps_established_tracks(small_checkpoint: Path) -> None:
    """Full buffers: a new track replaces an unconfirmed one that went a step unseen, never an established one."""
    service, log = make_service(small_checkpoint, max_tracks=3)
    observe(service, [1, 2], B0 - 2 * STEP)
    observe(service, [3], B0 - STEP - 100_000_000)  # seen once, 0.55 s before the new tracks: unconfirmed
    observe(service, [1, 2], B0)  # 1 and 2 span two steps: established
    observe(service, [4, 5], B0 + 50_000_000)
    held = {service.buffers.key(s)[1] for s in np.flatnonzero(service.buffers.in_use)}
    assert held == {1, 2, 4}
    assert service.dropped["evicted_max_tracks"] == 1 and service.dropped["refused_new_track"] == 1
    assert log.warnings("max_tracks")
    observe(service, [10, 11, 12, 13], B0 + 60_000_000)  # 4 was seen 10 ms ago: nothing can be replaced
    assert held == {service.buffers.key(s)[1] for s in np.flatnonzero(service.buffers.in_use)}
    assert service.dropped["refused_new_track"] == 5


def test_bad_observations_are_counted_warned_once_and_skipped(small_checkpoint: Path) -> None:
    service, log = make_service(small_checkpoint)
    observe(service, [1], B0)
    bad = TrackUpdate(
        keys=[("p", 2), ("p", 3), ("p", -1), ("p", MAX_TRACK_ID + 1), ("p", 6), ("p", 7), ("p", 8), ("p", 9), ("p", 10)],
        positions=np.array([[np.nan, 0], [np.inf, 1], [0, 0], [0, 0], [0, 0], [0, 0], [0, 0], [0, 0], [1, 1]], dtype=float),
        stamps_ns=np.array([B0] * 6 + [B0 - 5_000_000_000, B0 + 2 * STEP, B0], dtype=np.int64),
        frame_ids=["map", "map", "map", "map", "", "odom", "map", "map", "map"],
    )
    for _ in range(2):
        service.ingest_tracks(bad, B0 + 1)
    assert service.dropped == {
        "non_finite_position": 4, "id_out_of_range": 4, "empty_frame_id": 2, "frame_not_global": 2, "stamp_too_old": 2,
        "stamp_in_future": 2,
    }
    assert len(log.warnings()) == 6  # one per reason: the second message is within the throttle window
    assert any("'odom'" in w and "'map'" in w for w in log.warnings("frame_not_global"))
    observe(service, [1], B0 - 1, receive=B0 + 2)  # older than track 1's last detection
    assert service.dropped["stamp_out_of_order"] == 1
    assert {service.buffers.key(s)[1] for s in np.flatnonzero(service.buffers.in_use)} == {1, 10}
    service.tick(T0)  # still works
    assert service.ticks == 1


def test_zero_stamp_uses_receive_time_and_warns_once(small_checkpoint: Path) -> None:
    service, log = make_service(small_checkpoint)
    for n in range(3):
        service.ingest_tracks(TrackUpdate.observations(np.array([1]), walker(1, B0 + n * STEP)[None], 0, "map"), B0 + n * STEP)
        r = service.tick(T0 + n * STEP)
    assert r.ids.tolist() == [1]
    assert len(log.warnings("zero stamp")) == 1
    assert service.skipped["zero_stamp"] == 3


def test_clock_jumping_back_clears_the_buffers(small_checkpoint: Path) -> None:
    service, log = make_service(small_checkpoint)
    for n in range(3):
        observe(service, [1], B0 + n * STEP)
        service.tick(T0 + n * STEP)
    assert len(service.buffers) == 1
    r = service.tick(T0 - 10 * STEP)  # a looping bag starts again
    assert len(service.buffers) == 0 and len(r.ids) == 0
    assert log.warnings("clock jumped back")
    observe(service, [1], B0 - 11 * STEP)  # the same stamps again are accepted after the clear
    assert len(service.buffers) == 1


def test_steps_follow_the_timer_phase_and_rate(small_checkpoint: Path) -> None:
    """Detections buffered before the first tick are binned on that tick's grid, whatever its phase or rate."""
    service, _ = make_service(small_checkpoint, rate_hz=2.0)
    phase = 130_000_000  # a sim-time timer shows its phase only when it first fires
    detections = []
    for s in B0 + phase + np.arange(-7 * STEP, 2 * STEP, 100_000_000):  # 10 Hz
        observe(service, [4], int(s))
        detections.append((int(s), 4, walker(4, int(s))))
    for tick in (B0 + phase + DELAY, B0 + phase + DELAY + 500_000_000):  # 2 Hz: the grid moves by 0.5 s
        r = service.tick(tick)
        assert r.stamp_ns == tick - DELAY and r.ids.tolist() == [4]
        np.testing.assert_array_equal(r.history[:, column(r, 4)], expected_history(detections, 4, r.stamp_ns))


def test_delete_and_deleteall(small_checkpoint: Path) -> None:
    service, _ = make_service(small_checkpoint)
    for n in range(3):
        observe(service, [1, 2, 3], B0 + n * STEP)
        r = service.tick(T0 + n * STEP)
    assert r.ids.tolist() == [1, 2, 3]
    service.ingest_tracks(TrackUpdate([], np.zeros((0, 2)), np.zeros(0, np.int64), [], ended=[("", 2), ("", 99)]), B0 + 2 * STEP + 1)
    assert service.skipped["delete_unknown_track"] == 1
    stamp = B0 + 3 * STEP
    readded = TrackUpdate.observations(np.array([3]), walker(3, stamp)[None], stamp, "map")
    readded.clear = True  # DELETEALL, then track 3 again: 1 is forgotten, 3 keeps its history
    service.ingest_tracks(readded, stamp)
    r = service.tick(T0 + 3 * STEP)
    assert r.ids.tolist() == [3]
    assert sorted(r.withdrawn_ids.tolist()) == [1, 2]
    assert np.isfinite(r.history[:, column(r, 3)]).all(axis=1).sum() == 4


def test_map_frames_first_pass_and_equivalence(small_checkpoint: Path) -> None:
    service, log = make_service(small_checkpoint)
    ids = [1, 2, 3, 4]
    for n in range(3):
        observe(service, ids, B0 + n * STEP)
        r = service.tick(T0 + n * STEP)
    assert r.first_pass_only and len(log.infos("no map")) == 1
    occupied = np.zeros((120, 200), dtype=bool)
    occupied[:, ::3] = True  # walls everywhere near the walkers
    service.ingest_map(OccupancyMap(occupied, 0.1, np.array([-2.0, -12.0]), "odom"))
    observe(service, ids, B0 + 3 * STEP)
    r = service.tick(T0 + 3 * STEP)
    assert r.first_pass_only and service.dropped["map_frame_not_global"] == 1
    assert any("'odom'" in w and "'map'" in w for w in log.warnings("map_frame_not_global"))
    assert any("'odom'" in p for p in service.health().problems)
    grid = OccupancyMap(occupied, 0.1, np.array([-2.0, -12.0]), "map")
    service.ingest_map(grid)
    nodes = service.obstacle_nodes
    for n in (4, 5):
        observe(service, ids, B0 + n * STEP)
        r = service.tick(T0 + n * STEP)
        assert service.obstacle_nodes is nodes  # converted once per grid, not per tick
    assert not r.first_pass_only and len(r.obstacles) > 0
    direct = service.predictor.predict(r.history, ObstacleNodes(grid, service.predictor.config.obstacles))
    np.testing.assert_allclose(r.paths, direct.paths[:, :, direct.predicted], atol=1e-9)
    np.testing.assert_array_equal(r.obstacles, direct.obstacles)
    assert service.config.num_modes == r.paths.shape[0] == 3


def test_use_obstacles_false_runs_the_first_pass_only(small_checkpoint: Path) -> None:
    service, _ = make_service(small_checkpoint, use_obstacles=False, num_modes=2)
    service.ingest_map(OccupancyMap(np.ones((50, 50), dtype=bool), 0.2, np.array([-5.0, -5.0]), "map"))
    for n in range(3):
        observe(service, [1, 2], B0 + n * STEP)
        r = service.tick(T0 + n * STEP)
    assert r.first_pass_only and len(r.obstacles) == 0 and r.paths.shape == (2, 12, 2, 2)
    assert service.health().map_state == "disabled"


# --- live tuning (reconfigure) ------------------------------------------------------------------------------------------------------

def test_reconfigure_applies_tunables(small_checkpoint: Path) -> None:
    service, log = make_service(small_checkpoint)
    occupied = np.zeros((120, 200), dtype=bool)
    values = np.where(occupied, 100, 0).astype(np.int8)
    values[:, ::3] = 50  # obstacles only once the threshold is 50 or below
    service.ingest_map(OccupancyMap.from_values(values, 0.1, np.array([-2.0, -12.0]), 65, "map"))
    assert len(service.obstacle_nodes.points) == 0
    for n in range(3):
        observe(service, [1, 2, 3], B0 + n * STEP)
        r = service.tick(T0 + n * STEP)
    assert r.paths.shape[0] == 3 and len(r.obstacles) == 0
    service.reconfigure({"num_modes": 1, "occupied_threshold": 50, "obstacle_distance": 1.5, "edge_radius": 0.0,
                         "tick_delay_s": 0.2, "publish_fallback": False})
    assert service.config.num_modes == 1 and service.obstacle_nodes.config.obstacle_distance == 1.5
    assert len(service.obstacle_nodes.points) > 0  # the held grid's values were thresholded again
    assert service.predictor.config.model.edge_radius is None
    observe(service, [1, 2, 3], B0 + 3 * STEP)
    r = service.tick(T0 + 3 * STEP + DELAY)  # the new tick_delay_s: same t0 step
    assert r.stamp_ns == B0 + 3 * STEP
    assert r.paths.shape[0] == 1 and len(r.obstacles) > 0 and r.probabilities.shape == (1, 3)
    assert any("num_modes 3 -> 1" in t for t in log.infos("reconfigured"))


def test_a_threshold_that_occupies_the_same_cells_keeps_the_map(small_checkpoint: Path) -> None:
    """Catches a reconfigured ``occupied_threshold`` that leaves every cell as it was failing (the unchanged grid has
    no new obstacle nodes to install) or dropping the map: the change applies, the installed map and its nodes stay."""
    service, _ = make_service(small_checkpoint)
    values = np.zeros((60, 80), dtype=np.int8)
    values[:, 40] = 100
    service.ingest_map(OccupancyMap.from_values(values, 0.1, np.array([-2.0, -3.0]), 65, "map"))
    grid, nodes = service.map, service.obstacle_nodes
    assert len(nodes.points) > 0
    service.reconfigure({"occupied_threshold": 70})  # 100 stays occupied, 0 stays free
    assert service.config.occupied_threshold == 70
    assert service.map is grid and service.obstacle_nodes is nodes and len(nodes.points) > 0


@pytest.mark.parametrize(("changes", "reason"), [
    ({"obstacle_distnace": 1.0}, "unknown parameter"),
    ({"model_path": "other.pt"}, "model_path: read-only"),
    ({"max_tracks": 10, "num_modes": 2}, "max_tracks: read-only"),
    ({"global_frame": "odom"}, "global_frame: read-only"),
    ({"obstacle_distance": 11.0}, "obstacle_distance = 11.0 is outside"),
    ({"num_modes": 0}, "num_modes = 0 is outside"),
    ({"num_modes": 2, "cloud_modes": "best"}, "cloud_modes"),
    ({"use_obstacles": "yes"}, "use_obstacles"),
])
def test_reconfigure_rejects_with_the_reason_and_changes_nothing(small_checkpoint: Path, changes: dict, reason: str) -> None:
    service, _ = make_service(small_checkpoint)
    before = service.config
    with pytest.raises(ValueError, match=reason):
        service.reconfigure(changes)
    assert service.config is before and service.config.num_modes == 3


def test_reconfigure_refuses_more_modes_than_the_model(small_checkpoint: Path) -> None:
    service, _ = make_service(small_checkpoint)
    with pytest.raises(ValueError, match="num_modes = 4 but the model predicts 3"):
        service.reconfigure({"num_modes": 4})


def test_reconfigure_waits_for_the_running_tick(small_checkpoint: Path) -> None:
    """A change made while a tick runs applies after it: the tick sees one configuration throughout."""
    import threading

    service, _ = make_service(small_checkpoint)
    for n in range(2):
        observe(service, [1, 2], B0 + n * STEP)
        service.tick(T0 + n * STEP)
    observe(service, [1, 2], B0 + 2 * STEP)
    inside, release = threading.Event(), threading.Event()
    predict_many = service.predictor.predict_many
    seen: list[int] = []

    def slow_predict_many(*args, **kwargs):
        inside.set()
        release.wait(30)
        seen.append(service.config.num_modes)
        return predict_many(*args, **kwargs)

    service.predictor.predict_many = slow_predict_many
    results = []
    ticker = threading.Thread(target=lambda: results.append(service.tick(T0 + 2 * STEP)))
    ticker.start()
    assert inside.wait(30)
    changer = threading.Thread(target=lambda: service.reconfigure({"num_modes": 1}))
    changer.start()
    changer.join(0.2)
    assert changer.is_alive() and service.config.num_modes == 3  # blocked: the tick holds the service
    release.set()
    ticker.join(30)
    changer.join(30)
    assert seen == [3] and results[0].paths.shape[0] == 3
    assert service.config.num_modes == 1


def test_every_tunable_is_a_field_and_read_only_ones_are_not_tunable() -> None:
    names = set(ServiceConfig.__dataclass_fields__)
    assert ServiceConfig.RUNTIME_TUNABLE <= names
    fixed = {"model_path", "device", "rate_hz", "inference_threads", "backend", "max_tracks", "global_frame"}
    assert not fixed & ServiceConfig.RUNTIME_TUNABLE
    assert ServiceConfig(rate_hz=5).rate_hz == 5.0 and isinstance(ServiceConfig(rate_hz=5).rate_hz, float)


# --- fallback, probabilities ---------------------------------------------------------------------------------------------------------

def test_tracks_not_predicted_get_a_flagged_fallback(small_checkpoint: Path) -> None:
    """Seen at one step: stationary with fallback_radius_m; at two: constant velocity from them; not seen at t0: extrapolated
    from its last observation (hand-computed); withdrawn when gone, as model tracks are."""
    service, _ = make_service(small_checkpoint, fallback_radius_m=0.7)
    observe(service, [1, 3], B0 - STEP)
    observe(service, [1, 2, 3], B0)
    r = service.tick(T0)
    assert len(r.ids) == 0
    order = np.argsort(r.fallback_ids)
    assert r.fallback_ids[order].tolist() == [1, 2, 3]
    assert r.fallback_kind[order].tolist() == ["cv", "stationary", "cv"]
    np.testing.assert_allclose(r.fallback_radius[order], [0.0, 0.7, 0.0])
    future = B0 + (np.arange(12) + 1) * STEP
    k1 = int(np.flatnonzero(r.fallback_ids == 1)[0])
    np.testing.assert_allclose(r.fallback_paths[:, k1], walker(1, future), atol=1e-9)  # walkers are straight lines
    k2 = int(np.flatnonzero(r.fallback_ids == 2)[0])
    np.testing.assert_allclose(r.fallback_paths[:, k2], np.repeat(walker(2, B0)[None], 12, axis=0))
    assert r.paths.shape == (3, 12, 0, 2) and r.frame_id == "map"
    # 1 is seen at 3 steps now and predicted by the model; 3 is not seen at t0: constant velocity from its last two
    observe(service, [1], B0 + STEP)
    r = service.tick(T0 + STEP)
    assert r.ids.tolist() == [1] and sorted(r.fallback_ids.tolist()) == [2, 3]
    k3 = int(np.flatnonzero(r.fallback_ids == 3)[0])
    np.testing.assert_allclose(r.fallback_paths[:, k3], walker(3, future + STEP), atol=1e-9)
    np.testing.assert_allclose(r.probabilities.sum(axis=0), 1.0, atol=1e-6)  # per track, modes most likely first
    assert (np.diff(r.probabilities, axis=0) <= 0).all()
    assert r.ranked == service.predictor.ranked
    service.ingest_tracks(TrackUpdate([], np.zeros((0, 2)), np.zeros(0, np.int64), [], ended=[("", 2)]), B0 + STEP + 1)
    r = service.tick(T0 + 2 * STEP)
    assert 2 in r.withdrawn_ids.tolist() and 2 not in r.fallback_ids.tolist()


def test_publish_fallback_false_gives_none(small_checkpoint: Path) -> None:
    service, _ = make_service(small_checkpoint, publish_fallback=False)
    observe(service, [1], B0)
    r = service.tick(T0)
    assert len(r.fallback_ids) == 0 and r.fallback_paths.shape == (12, 0, 2)
    assert service.health().tracks_fallback == 0
