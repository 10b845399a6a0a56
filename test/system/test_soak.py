"""Soak: 200 tracks at 10 Hz for 10 simulated minutes with churn, through the node's own callbacks.

Tracks appear and vanish (mean life 40 s), and ids come back after their track
was forgotten. Sim time (as the bag replay): 6000 tracker messages and 1500
timer ticks run as fast as the CPU allows. A small random-init model keeps the
cost down: this is about the node's memory, buffers and deadline accounting,
not the model (the benchmark times the real one).

"No tick over budget" is asserted on the CPU time of each tick (``time.thread_time``):
no tick may use more CPU than one period. Wall-clock time on a shared machine
also counts the time other processes hold the core, so it is only reported.
The node's deadline-miss counter is checked against the test's own clock: every
150th tick is held up 0.45 s inside the service (a sleep: wall time, no CPU), and
the counter must equal the ticks the test itself timed over the period.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.core.service import PredictionService, ServiceConfig
from stgnit_ros.ros.callbacks import PredictorCallbacks

START = 5_000_000_000_000
TRACKER_DT = 100_000_000  # 10 Hz
MINUTES = int(__import__("os").environ.get("SOAK_MINUTES", "10"))
VISIBLE = 200
MAX_TRACKS = 230  # room for 200 live tracks and some of the vanished, not for all: eviction happens
ID_POOL = 600  # ids are drawn from here, so they are reused after their earlier track was forgotten


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


class ChurningTracker:
    """200 people in a 30 m square; each vanishes with rate 1/40 s and is replaced by a new person (a new id)."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.pos = self.rng.uniform(0, 30, (VISIBLE, 2))
        self.vel = self.rng.normal(0, 0.8, (VISIBLE, 2))
        self.ids = self.rng.choice(ID_POOL, VISIBLE, replace=False)
        self.markers = [Marker(ns="people", type=Marker.CYLINDER, action=Marker.ADD) for _ in range(VISIBLE)]
        for m in self.markers:
            m.header.frame_id = "map"
            m.pose.orientation.w = 1.0
        self.appeared = 0

    def step(self, dt: float) -> None:
        self.pos += self.vel * dt
        out = (self.pos < 0) | (self.pos > 30)
        self.vel[out] *= -1
        gone = np.flatnonzero(self.rng.random(VISIBLE) < dt / 40.0)
        if len(gone):
            free = np.setdiff1d(np.arange(ID_POOL), self.ids)
            self.ids[gone] = self.rng.choice(free, len(gone), replace=False)
            self.pos[gone] = self.rng.uniform(0, 30, (len(gone), 2))
            self.appeared += len(gone)

    def message(self, stamp_ns: int) -> MarkerArray:
        """The current crowd as a MarkerArray (the same Marker objects, refilled: as a tracker would)."""
        stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        for m, track_id, (x, y) in zip(self.markers, self.ids.tolist(), self.pos.tolist()):
            m.id = track_id
            m.header.stamp = stamp
            m.pose.position.x, m.pose.position.y = x, y
        return MarkerArray(markers=self.markers)


def test_soak_200_tracks_10_minutes_with_churn(tiny_checkpoint: Path, record_property) -> None:
    # A 2 m edge radius keeps the graph small: this soak is about buffers and memory (the benchmark times the default radius).
    config = ServiceConfig(model_path=str(tiny_checkpoint), max_tracks=MAX_TRACKS, num_modes=1, edge_radius=2.0)
    service = PredictionService.from_config(config, log=lambda level, text: None)
    cb = PredictorCallbacks(service)
    tracker = ChurningTracker()
    period = config.period_ns
    next_tick = START + round(config.tick_delay_s * 1e9)
    latencies, cpu_s, predicted, held, rss_per_minute = [], [], [], [], []
    rss_start = None
    t = START
    end = START + MINUTES * 60 * 1_000_000_000
    capacity_arrays = (service.buffers.positions.shape, service.buffers.stamps.shape)
    stall_every, stall_s = 150, 1.125 * period * 1e-9  # a tick held up past its deadline now and then
    real_tick, n_tick = service.tick, [0]

    def tick(now_ns: int):
        n_tick[0] += 1
        if n_tick[0] % stall_every == 0:
            time.sleep(stall_s)
        return real_tick(now_ns)

    service.tick = tick
    wall_s = []  # each tick callback's wall time, on the test's own clock around the call
    while t < end:
        t += TRACKER_DT
        tracker.step(TRACKER_DT * 1e-9)
        cb.on_tracks(tracker.message(t), t)
        while next_tick <= t:
            cpu, wall = time.thread_time(), time.perf_counter()
            out = cb.on_tick(next_tick)
            wall_s.append(time.perf_counter() - wall)
            cpu_s.append(time.thread_time() - cpu)
            assert out is not None, dict(service.dropped)
            latencies.append(service.latencies[-1])  # what the node measured for its deadline accounting
            predicted.append(len(out[0].ids))
            held.append(len(service.buffers))
            next_tick += period
            if (next_tick - START) % 60_000_000_000 < period:
                rss_per_minute.append(rss_mb())
            if rss_start is None and next_tick - START > 60 * 1_000_000_000:
                rss_start = rss_mb()  # after one simulated minute: imports, caches and allocator pools are warm
    rss_end = rss_mb()
    lat_ms = np.asarray(latencies) * 1e3
    wall = np.asarray(wall_s)
    stalled = len(wall) // stall_every
    summary = (
        f"soak: {len(lat_ms)} ticks, tick p50 {np.percentile(lat_ms, 50):.1f} ms, p99 {np.percentile(lat_ms, 99):.1f} ms, "
        f"max {lat_ms.max():.1f} ms (budget {period / 1e6:.0f} ms), deadline misses {service.deadline_misses}; "
        f"CPU per tick p50 {1e3 * np.median(cpu_s):.1f} ms, max {1e3 * max(cpu_s):.1f} ms; "
        f"RSS {rss_start:.1f} MB at 1 min, {rss_end:.1f} MB at {MINUTES} min; tracks held max {max(held)} (max_tracks {MAX_TRACKS}); "
        f"{tracker.appeared} tracks appeared, evicted {service.dropped.get('evicted_max_tracks', 0)}, "
        f"refused while full {service.dropped.get('refused_new_track', 0)} detections, predicted p50 {np.median(predicted[150:]):.0f}, "
        f"forgotten stale {service.skipped.get('stale_track', 0)}; RSS each minute (MB): {[round(r) for r in rss_per_minute]}"
    )
    print(summary)
    record_property("soak", summary)
    assert len(lat_ms) == MINUTES * 60 * 1e9 // period
    # The node's deadline counter counts exactly the ticks the test timed over a period: the stalled ones (and any
    # the machine held up as long; the node's own timing lies within the test's, so none can be counted twice).
    assert stalled >= 2 and (wall > period * 1e-9).sum() >= stalled
    assert service.deadline_misses == int((wall > period * 1e-9).sum())
    assert max(cpu_s) < period * 1e-9  # no tick over budget (CPU time: what the tick itself costs)
    # Buffers bounded, memory flat.
    assert max(held) <= MAX_TRACKS and service.buffers.capacity == MAX_TRACKS
    assert (service.buffers.positions.shape, service.buffers.stamps.shape) == capacity_arrays
    assert len(service.buffers.namespaces) == 1
    assert rss_end - rss_start < 30.0
    # Churn happened and was absorbed: ids were reused, the buffers ran (nearly) full of live and vanished tracks (a new
    # track replaces only unconfirmed ones; anything refused is counted), and the live crowd is predicted.
    assert tracker.appeared > 100 * MINUTES and max(held) >= MAX_TRACKS - 5
    assert "internal_error" not in service.dropped
    assert np.median(predicted[150:]) >= 0.9 * VISIBLE


HOSTILE_MINUTES = float(__import__("os").environ.get("SOAK_HOSTILE_MINUTES", "2"))


def test_soak_a_hostile_stack(tiny_checkpoint: Path, record_property) -> None:
    """Every stack fault at once, for 2 simulated minutes: 6 walkers from a tracker lagging 1.0 s (10 Hz), a junk
    source of 300 fresh ids per message at 30 Hz (namespace ``junk``), a glitch marker at 9.9e6 m, a second tracker in
    ``odom`` with no transform source, one walker's id jumping 80 m every 10 s, and the map re-published unchanged at 1 Hz.
    The walkers are predicted in every output once their history filled, everything else is counted, memory stays flat."""
    from stgnit_ros.core.obstacles import OccupancyMap
    from stgnit_ros.core.service import TrackUpdate
    from stgnit_ros.ros.messages import occupancy_grid_message, track_markers_message

    config = ServiceConfig(model_path=str(tiny_checkpoint), max_tracks=500, max_predicted_tracks=100)
    service = PredictionService.from_config(config, log=lambda level, text: None)
    cb = PredictorCallbacks(service)
    rng = np.random.default_rng(1)
    occupied = np.zeros((200, 300), dtype=bool)
    occupied[150:152, :] = True
    grid_msg = occupancy_grid_message(OccupancyMap(occupied, 0.1, np.array([-10.0, -10.0]), "map"), START)
    period = config.period_ns
    lag = 1_000_000_000
    ids = np.arange(6)
    events = []
    end = START + round(HOSTILE_MINUTES * 60e9)
    for t in range(START, end, 33_333_333):
        events.append((t, "junk"))
    for t in range(START, end, TRACKER_DT):
        events += [(t, "walkers"), (t, "odom")]
    for t in range(START, end, 1_000_000_000):
        events.append((t, "map"))
    for t in range(START + 100_000_000, end, period):
        events.append((t, "tick"))
    events.sort(key=lambda e: e[0])
    next_junk = 1_000_000
    outputs, latencies, rss_start = [], [], None
    for t, kind in events:
        if kind == "junk":
            junk = np.arange(next_junk, next_junk + 300)
            next_junk += 300
            service.ingest_tracks(TrackUpdate.observations(junk, rng.uniform(-30, 30, (300, 2)), t, "map", "junk"), t)
        elif kind == "walkers":
            s = t - lag
            x = 20.0 - np.abs(0.9 * (s - START) / 1e9 % 80.0 - 40.0)  # to and fro along 40 m
            pos = np.stack([x + 1.5 * ids, -1.2 * ids], axis=1)
            msg_ids, msg_pos = np.append(ids, 99), np.vstack([pos, [9.9e6, 0.0]])
            if (t - START) % 10_000_000_000 == 0 and t > START:
                msg_pos[0] += 80.0  # one walker's detection is 80 m off for one message
            cb.on_tracks(track_markers_message(msg_ids, msg_pos, "map", s), t)
        elif kind == "odom":
            cb.on_tracks(track_markers_message(np.arange(3), rng.uniform(-5, 5, (3, 2)), "odom", t, namespace="other"), t)
        elif kind == "map":
            cb.on_map(grid_msg, t)
        else:
            out = cb.on_tick(t)
            assert out is not None, dict(service.dropped)
            latencies.append(service.latencies[-1])
            outputs.append({i for ns, i in out[0].keys if ns == "people"})
            if rss_start is None and t - START > 30e9:
                rss_start = rss_mb()
    rss_end = rss_mb()
    first = next(k for k, o in enumerate(outputs) if set(ids) <= o)
    held = sum(set(ids) <= o for o in outputs[first:])
    lat_ms = np.asarray(latencies) * 1e3
    counters = {**dict(service.dropped), **{f"skipped {k}": v for k, v in service.skipped.items()}}
    summary = (f"hostile soak: {len(outputs)} ticks, walkers all predicted in {held} of {len(outputs) - first} outputs after "
               f"tick {first}; tick p50 {np.percentile(lat_ms, 50):.1f} ms, p99 {np.percentile(lat_ms, 99):.1f} ms; "
               f"RSS {rss_start:.1f} -> {rss_end:.1f} MB; counters {counters}")
    print(summary)
    record_property("hostile_soak", summary)
    assert first <= 8 and held == len(outputs) - first
    assert service.dropped["frame_not_global"] == 3 * len(range(START, end, TRACKER_DT))
    assert service.dropped["impossible_jump"] == len(range(START + 10_000_000_000, end, 10_000_000_000))
    assert "track_restarted" not in service.skipped
    assert service.dropped["refused_new_track"] > 0 and service.skipped["map_unchanged"] == len(range(START, end, 1_000_000_000)) - 1
    assert "internal_error" not in service.dropped and "stamp_too_late" not in service.dropped
    assert service.health().scene_groups >= 2
    assert rss_end - rss_start < 30.0
