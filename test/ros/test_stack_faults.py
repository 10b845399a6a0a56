"""What a careless or hostile robot stack does to the service: lagging stamps, floods of
junk tracks, glitch markers and impossible jumps, big and re-published maps, late ticks.

Each test drives the service the way the robot does (the node's callbacks with real MarkerArrays, or the service API
with what ``track_update_from_markers`` makes of them, where a flood of thousands of markers per message would only
measure message building), in simulated time, and names the figure it protects.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.service import PredictionService, ServiceConfig, TickResult, TrackUpdate
from stgnit_ros.ros.callbacks import PredictorCallbacks
from stgnit_ros.ros.messages import track_markers_message
from test.conftest import LogRecorder as Log
from test.conftest import walking_scene

START = 1_000_000_000_000
PERIOD = 400_000_000
DELAY = 100_000_000
TRACKER_DT = 100_000_000  # 10 Hz
N_WALKERS = 6


def make(checkpoint: Path, **overrides) -> tuple[PredictorCallbacks, Log]:
    log = Log()
    service = PredictionService.from_config(ServiceConfig(model_path=str(checkpoint), **overrides), log=log)
    return PredictorCallbacks(service), log


def walkers(t_ns: int | np.ndarray, n: int = N_WALKERS) -> np.ndarray:
    """``[..., n, 2]`` positions of ``n`` walkers at ``t_ns`` (straight lines, about 1 m/s, 1.5 m apart)."""
    t = (np.asarray(t_ns, dtype=np.float64)[..., None] - START) / 1e9
    ids = np.arange(n)
    return np.stack([0.9 * t + 1.5 * ids, 0.3 * t * (ids % 3 - 1) - 1.2 * ids], axis=-1)


def run(cb: PredictorCallbacks, seconds: float, lag_ns: int = 0, extra=None, start: int = START) -> list[TickResult]:
    """A 10 Hz tracker whose stamps lag its publishing by ``lag_ns`` and a 2.5 Hz timer (phase 0.1 s), for ``seconds``;
    ``extra(t_ns)`` is called at every tracker period before its message (other traffic up to ``t_ns``). Returns the
    tick results."""
    results = []
    next_tick = start + DELAY
    t = start
    while t < start + round(seconds * 1e9):
        t += TRACKER_DT
        while next_tick <= t:
            out = cb.on_tick(next_tick)
            assert out is not None, dict(cb.service.dropped)
            results.append(out[0])
            next_tick += PERIOD
        if extra is not None:
            extra(t)
        stamp = t - lag_ns
        cb.on_tracks(track_markers_message(np.arange(N_WALKERS), walkers(stamp), "map", stamp), t)
    return results


# --- 1. late stamps -------------------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("lag_s", [0.6, 1.0, 2.0])
def test_a_lagging_tracker_is_predicted_within_the_tolerance(tiny_checkpoint: Path, lag_s: float) -> None:
    """A lagging tracker (before the fix: 0 of 6 predicted at -0.6, -1.0, -2.0 s): with max_latency_s = 2.5, all 6 walkers are predicted
    in every tick once 3 steps of their history are in; t0 is moved back by whole steps, the stamps stay 0.4 s apart;
    input_lag_ms shows the lag and nothing is dropped or warned."""
    cb, log = make(tiny_checkpoint, max_latency_s=2.5)
    lag_ns = round(lag_s * 1e9)
    results = run(cb, 8.0, lag_ns)
    counts = [len(r.ids) for r in results]
    first = counts.index(N_WALKERS)
    assert first <= 4 + int(lag_s / 0.4) and all(c == N_WALKERS for c in counts[first:])
    stamps = np.array([r.stamp_ns for r in results])
    assert (np.diff(stamps) >= 0).all()  # output stamps never go back ...
    settled = next(k for k, r in enumerate(results) if r.latency_ns > 0 and not r.t0_shift_steps.any())
    assert settled <= first + 1 + int(lag_s / 0.4) and (np.diff(stamps[settled:]) == PERIOD).all()  # ... and then step on
    assert all(not r.t0_shift_steps.any() for r in results[settled:])
    last = results[-1]
    assert last.latency_ns > 0 and last.latency_ns % PERIOD == 0
    tick_ns = last.stamp_ns + DELAY + last.latency_ns
    newest = tick_ns - TRACKER_DT - lag_ns  # the last message before the tick
    assert last.stamp_ns - PERIOD < newest <= last.stamp_ns  # t0 is the step of the newest detection
    # the position at t0's instant, extrapolated from the newest detections (history_sampling interpolate, the default)
    np.testing.assert_allclose(last.history[-1], walkers(last.stamp_ns)[last.scene_ids], atol=1e-9)
    health = cb.service.health()
    assert abs(health.input_lag_ms - lag_s * 1e3) < 1.0
    assert health.problems == [] and dict(cb.service.dropped) == {} and not log.warnings()


def test_a_tracker_lagging_beyond_the_tolerance_is_counted_warned_and_reported(tiny_checkpoint: Path) -> None:
    """-2.0 s with max_latency_s = 1.5: every detection is counted (stamp_too_late), warned once per 10 s, and the
    diagnostics are WARN with the reason; never a silent "OK, predicting 0 of 6"."""
    cb, log = make(tiny_checkpoint, max_latency_s=1.5)
    results = run(cb, 8.0, lag_ns=2_000_000_000)
    assert all(len(r.ids) == 0 for r in results)
    assert cb.service.dropped["stamp_too_late"] == N_WALKERS * 80
    (warning,) = log.warnings("stamp_too_late")
    assert "max_latency_s = 1.5" in warning
    health = cb.service.health()
    assert abs(health.input_lag_ms - 2000.0) < 1.0
    assert any("lag the clock by 2.00 s" in p for p in health.problems)
    status = cb.on_diagnostics(START + 8_000_000_000).status[0]
    level = status.level[0] if isinstance(status.level, (bytes, bytearray)) else int(status.level)
    assert level == 1 and "max_latency_s" in status.message


def test_a_lagging_tracker_next_to_a_prompt_one_is_predicted_at_its_own_t0(tiny_checkpoint: Path) -> None:
    """A prompt LiDAR tracker (namespace ``lidar``) and a camera tracker lagging 1.0 s (``camera``) on one node: both are
    predicted in every tick; the camera's tracks at their own t0 (2 steps earlier), their paths continued to the tick's
    t0: equal to what a node fed by the camera alone predicts, 2 steps on (1e-6 m)."""

    def feed(cb: PredictorCallbacks, lidar: bool, camera: bool) -> list[TickResult]:
        results, next_tick, t = [], START + DELAY, START
        while t < START + 6_000_000_000:
            t += TRACKER_DT
            while next_tick <= t:
                results.append(cb.on_tick(next_tick)[0])
                next_tick += PERIOD
            if lidar:
                cb.on_tracks(track_markers_message(np.arange(3), walkers(t, 3), "map", t, namespace="lidar"), t)
            if camera:
                s = t - 1_000_000_000
                cb.on_tracks(track_markers_message(np.arange(10, 13), walkers(s, 3) + [0.0, 20.0], "map", s, namespace="camera"), t)
        return results

    both = feed(make(tiny_checkpoint)[0], True, True)
    alone = feed(make(tiny_checkpoint)[0], False, True)
    last, ref = both[-1], alone[-1]
    assert last.latency_ns == 0 and ref.latency_ns == 2 * PERIOD
    assert all(sorted(r.ids.tolist()) == [0, 1, 2, 10, 11, 12] for r in both[-6:])
    cam = np.flatnonzero(np.isin(last.scene_ids, [10, 11, 12]))
    assert (last.t0_shift_steps[cam] == 2).all() and (np.delete(last.t0_shift_steps, cam) == 0).all()
    mine = by_id(last, np.array([10, 11, 12]))
    theirs = by_id(ref, np.array([10, 11, 12]))
    np.testing.assert_allclose(mine[:, :10], theirs[:, 2:], atol=1e-6, rtol=0)


# --- 2. floods ------------------------------------------------------------------------------------------------------------------------

def junk_flood(service: PredictionService, per_message: int, fresh: bool, namespace: str, rng: np.random.Generator):
    """A 30 Hz source of ``per_message`` markers (fresh ids each message, or the same ones) around the walkers."""
    state = {"next_id": 10_000, "last": None}

    def extra(t_ns: int) -> None:
        last = state["last"] if state["last"] is not None else t_ns - TRACKER_DT
        for s in range(last + 33_333_333, t_ns + 1, 33_333_333):
            if fresh:
                ids = np.arange(state["next_id"], state["next_id"] + per_message)
                state["next_id"] += per_message
            else:
                ids = np.arange(10_000, 10_000 + per_message)
            pos = rng.uniform(-30.0, 30.0, (per_message, 2))
            service.ingest_tracks(TrackUpdate.observations(ids, pos, s, "map", namespace), s)
            state["last"] = s

    return extra


@pytest.mark.parametrize(("per_message", "fresh", "namespace", "junk_first"), [
    (2000, True, "junk", True),  # 2000 fresh ids per message at 30 Hz from another source, before the walkers
    (300, True, "junk", True),
    (2000, False, "junk", True),  # the same 2000 ids each message: they become established, and hold the buffers first
    (2000, True, "people", False),  # fresh junk in the walkers' own namespace once they are established
    (2000, True, "people", True),  # ... and before them: junk is replaced only once a step old, the walkers' 2nd detection is in time
])
def test_a_flood_of_junk_does_not_evict_the_walkers(tiny_checkpoint: Path, per_message: int, fresh: bool, namespace: str,
                                                    junk_first: bool) -> None:
    """A flood (before the fix, the walkers were in 0 of 74 outputs): the 6 walkers are predicted in every output once their
    history fills; the junk is counted (evicted / refused); the model sees at most max_predicted_tracks tracks a tick."""
    cb, log = make(tiny_checkpoint, max_tracks=500, max_predicted_tracks=100)
    service = cb.service
    flood = junk_flood(service, per_message, fresh, namespace, np.random.default_rng(0))
    start = START
    if junk_first:
        flood(START - 200_000_000)
    else:
        run(cb, 2.0)
        start += 2_000_000_000
    results = run(cb, 6.0, extra=flood, start=start)
    counts = [len([k for k in r.keys if k[0] == "people"]) for r in results]
    first = counts.index(N_WALKERS)
    assert first <= 6 and all(c == N_WALKERS for c in counts[first:]), counts
    assert len(service.buffers) == 500
    assert all(len(r.scene_ids) <= 500 for r in results)
    assert service.dropped["refused_new_track"] + service.dropped["evicted_max_tracks"] > per_message
    assert log.warnings("max_tracks")
    assert all(len(r.ids) <= 100 and len(r.fallback_ids) <= 100 for r in results)  # the tick's work is capped
    assert service.dropped["over_max_fallback"] > 0


def test_max_predicted_tracks_caps_the_model_and_the_rest_fall_back(tiny_checkpoint: Path) -> None:
    cb, log = make(tiny_checkpoint, max_predicted_tracks=20, edge_radius=2.0)
    service = cb.service
    ids = np.arange(60)
    for k in range(4):
        t = START + k * PERIOD
        seen = ids if k else ids[:30]  # 0..29 are seen at one step more: they go first
        pos = np.stack([0.5 * k + (seen % 10) * 3.0, (seen // 10) * 3.0], axis=1)
        service.ingest_tracks(TrackUpdate.observations(seen, pos, t, "map"), t)
        r = service.tick(t + DELAY)
    assert len(r.ids) == 20 and set(r.ids.tolist()) <= set(range(30))
    assert len(r.fallback_ids) == 20 and not set(r.fallback_ids.tolist()) & set(r.ids.tolist())
    # per tick: 10 then 40 over the model's cap; 10, 40, 20, 20 fallbacks over it
    assert service.dropped["over_max_predicted"] == 50 and service.dropped["over_max_fallback"] == 90
    assert log.warnings("max_predicted_tracks")


# --- 4. outliers ----------------------------------------------------------------------------------------------------------------------

def feed_scene(cb: PredictorCallbacks, hist: np.ndarray, ids: np.ndarray, shift: np.ndarray | None = None) -> TickResult:
    shift = np.zeros(2) if shift is None else shift
    for k in range(hist.shape[0]):
        t = START + k * PERIOD
        seen = np.isfinite(hist[k]).all(axis=1)
        cb.on_tracks(track_markers_message(ids[seen], hist[k, seen] + shift, "map", t), t)
    return cb.on_tick(START + (hist.shape[0] - 1) * PERIOD + DELAY)[0]


def by_id(result: TickResult, ids: np.ndarray) -> np.ndarray:
    cols = [int(np.flatnonzero(result.ids == i)[0]) for i in ids]
    return result.paths[:, :, cols]


def test_a_glitch_marker_far_away_does_not_change_the_others(small_checkpoint: Path) -> None:
    """A far-off marker (before the fix, one marker at 9.9e6 m raised the others' median endpoint error 0.22 -> 0.49 m): the others'
    predictions with the glitch equal those without it (1e-6 m); it is predicted as a scene of its own."""
    hist, _ = walking_scene(6, seed=5)
    ids = np.arange(6)
    clean_cb, _ = make(small_checkpoint)
    clean = feed_scene(clean_cb, hist, ids)
    glitch_cb, _ = make(small_checkpoint)
    with_glitch = np.concatenate([hist, np.broadcast_to([9.9e6, 0.0], (8, 1, 2))], axis=1)
    glitched = feed_scene(glitch_cb, with_glitch, np.append(ids, 77))
    assert sorted(glitched.ids.tolist()) == [0, 1, 2, 3, 4, 5, 77] and glitched.scene_groups == 2
    np.testing.assert_allclose(by_id(glitched, ids), by_id(clean, ids), atol=1e-6, rtol=0)
    assert glitch_cb.service.health().scene_groups == 2


def test_utm_sized_coordinates_predict_as_near_the_origin(small_checkpoint: Path) -> None:
    """UTM frames (x ~ 5e5, y ~ 5e6 m) give the same predictions as the same scene near the origin (1e-4 m)."""
    hist, _ = walking_scene(6, seed=6, gap_prob=0.2)
    ids = np.arange(6)
    shift = np.array([512_345.25, 5_012_345.75])
    near_cb, _ = make(small_checkpoint)
    near = feed_scene(near_cb, hist, ids)
    utm_cb, _ = make(small_checkpoint)
    utm = feed_scene(utm_cb, hist, ids, shift)
    assert near.ids.tolist() == utm.ids.tolist() and len(near.ids) > 0
    np.testing.assert_allclose(utm.paths - shift, near.paths, atol=1e-4, rtol=0)


def test_impossible_jumps_are_rejected_and_a_moved_track_restarts(small_checkpoint: Path) -> None:
    """A detection 100 m off for one message is counted (impossible_jump) and the track's prediction is as without it;
    three in a row (the tracker re-used the id) restart the track at the new place."""
    hist, _ = walking_scene(4, seed=7)
    ids = np.arange(4)
    outs = []
    for glitch in (False, True):
        cb, log = make(small_checkpoint)
        for k in range(8):
            t = START + k * PERIOD
            cb.on_tracks(track_markers_message(ids, hist[k], "map", t), t)
            if glitch and k == 5:
                bad = t + 150_000_000
                cb.on_tracks(track_markers_message(ids[:1], hist[k, :1] + [100.0, 0.0], "map", bad), bad)
        outs.append(cb.on_tick(START + 7 * PERIOD + DELAY)[0])
    assert cb.service.dropped["impossible_jump"] == 1 and log.warnings("max_speed_mps")
    np.testing.assert_array_equal(outs[1].history, outs[0].history)
    np.testing.assert_allclose(outs[1].paths, outs[0].paths, atol=1e-9)
    for k in range(3):  # track 0 is now somewhere else for good
        t = START + (8 + k) * PERIOD
        moved = hist[7].copy()
        moved[0] += [100.0 + 0.4 * k, 0.0]
        cb.on_tracks(track_markers_message(ids, moved, "map", t), t)
    assert cb.service.dropped["impossible_jump"] == 3 and cb.service.skipped["track_restarted"] == 1
    r = cb.on_tick(START + 10 * PERIOD + DELAY)[0]
    col = int(np.flatnonzero(r.scene_ids == 0)[0])
    assert np.isfinite(r.history[:, col]).all(axis=1).sum() == 1  # only the detection at the new place


# --- 5. maps and late ticks -----------------------------------------------------------------------------------------------------------

def test_an_identical_map_is_skipped_and_conversion_is_split(tiny_checkpoint: Path) -> None:
    """a grid re-published unchanged (map_server re-latching, 1-10 Hz) is not converted again (counted
    map_unchanged); prepare_map changes nothing (it runs off the timer's thread), install_map makes it current."""
    cb, _ = make(tiny_checkpoint)
    service = cb.service
    occupied = np.zeros((400, 400), dtype=bool)
    occupied[100:300:5, ::2] = True
    grid = OccupancyMap(occupied, 0.05, np.array([-10.0, -10.0]), "map")
    service.ingest_map(grid)
    nodes = service.obstacle_nodes
    for _ in range(5):
        again = OccupancyMap(occupied.copy(), 0.05, np.array([-10.0, -10.0]), "map")
        prepared = service.prepare_map(again)
        assert prepared.unchanged and prepared.nodes is None
        service.install_map(prepared)
    assert service.obstacle_nodes is nodes and service.skipped["map_unchanged"] == 5
    moved = OccupancyMap(occupied, 0.05, np.array([-10.0, -9.0]), "map")  # same cells elsewhere: a new map
    prepared = service.prepare_map(moved)
    assert not prepared.unchanged and service.map is grid and service.obstacle_nodes is nodes
    results = run(cb, 1.3)
    assert not results[-1].first_pass_only
    service.install_map(prepared)
    assert service.map is moved and service.obstacle_nodes is prepared.nodes
    assert service.skipped["map_unchanged"] == 5


def test_late_ticks_count_the_missed_periods(tiny_checkpoint: Path) -> None:
    """A tick that comes 1.2 s after the previous one (a stalled timer) counts 2 missed periods as deadline misses."""
    cb, log = make(tiny_checkpoint)
    service = cb.service
    service.tick(START)
    service.tick(START + PERIOD)
    service.tick(START + 4 * PERIOD)
    health = service.health()
    assert health.missed_ticks == 2 and health.deadline_misses == 2
    assert log.warnings("2 timer periods passed with no tick")
    service.tick(START + 5 * PERIOD)
    assert service.health().missed_ticks == 2


def test_spatial_groups_link_chains_and_put_the_largest_first() -> None:
    from stgnit_ros.core.scenes import spatial_groups

    queue = np.stack([np.arange(10) * 30.0, np.zeros(10)], axis=1)  # 270 m long, 30 m apart: one group at 50 m
    points = np.vstack([[[9.9e6, 0.0]], queue, [[0.0, 500.0], [10.0, 500.0]]])
    labels = spatial_groups(points, 50.0)
    assert labels.tolist() == [2] + [0] * 10 + [1, 1]
    assert (spatial_groups(points, 0.0) == 0).all() and (spatial_groups(queue, 20.0) == np.arange(10)).all()


def test_made_up_namespaces_do_not_grow_the_state(tiny_checkpoint: Path) -> None:
    cb, _ = make(tiny_checkpoint, max_tracks=20)
    service = cb.service
    for k in range(400):
        t = START + k * TRACKER_DT
        service.ingest_tracks(TrackUpdate.observations(np.arange(3), walkers(t, 3), t, "map", f"ns{k}"), t)
        if k % 4 == 0:
            service.tick(t + DELAY)
    assert len(service.buffers.namespaces) <= 2 * 20 + 16 + 3 and len(service.tracks.receive_ns) <= 2 * 20 + 16 + 3 + 16
