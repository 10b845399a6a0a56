"""Output identity is the input identity: two trackers with overlapping ids are all in every output.

Each tracker numbers its tracks from 1 in its own marker namespace. The outputs name each track by its source
(marker ns ``stgnit/<source ns>/mode<k>``, id = source id; the typed output's ``source_namespace`` /
``source_id``) and the cloud carries an output ``track_id`` unique among the tracks held, one per track
lifetime, not given to another person within the cloud's lifetime horizon (``core/output_ids.py``).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.config import STEP_S, T_PRED
from stgnit_ros.core.service import PredictionService, ServiceConfig, TrackUpdate
from stgnit_ros.ros.callbacks import PredictorCallbacks
from stgnit_ros.ros.messages import track_markers_message
from stgnit_ros.ros.path_markers import path_markers_by_source
from stgnit_ros.ros.point_cloud import cloud_points
from test.ros.test_costmap_source import NAV2_SENSOR_QOS, spin_until
from test.ros.test_node import predictor_and_peer

pytestmark = pytest.mark.usefixtures("rclpy_context")

START = 1_000_000_000_000
PERIOD = 400_000_000
DELAY = 100_000_000


def two_trackers(t_ns: int, s: float | None = None) -> MarkerArray:
    """One ``tracks`` array stamped ``t_ns``: namespaces ``front`` and ``rear``, ids 1-3 each (six people, 2 m apart)
    ``s`` seconds into their walk (default: since ``START``)."""
    s = (t_ns - START) / 1e9 if s is None else s
    ids = np.arange(1, 4)
    front = track_markers_message(ids, np.stack([0.8 * s + 2.0 * ids, np.full(3, 1.0)], 1), "map", t_ns, "front")
    rear = track_markers_message(ids, np.stack([-0.8 * s - 2.0 * ids, np.full(3, -3.0)], 1), "map", t_ns, "rear")
    return MarkerArray(markers=[*front.markers, *rear.markers])


SIX = {(ns, i) for ns in ("front", "rear") for i in (1, 2, 3)}


def drawn(markers: MarkerArray) -> set[tuple[str, int]]:
    """The (source namespace, id) of every person with a path in ``markers`` (mode 0 or fallback)."""
    out = {(ns, i) for ns, i, k in path_markers_by_source(markers) if k == 0}
    return out | {(m.ns[len("stgnit/"):-len("/fallback")], m.id) for m in markers.markers
                  if m.action == Marker.ADD and m.ns.startswith("stgnit/") and m.ns.endswith("/fallback")}


def test_two_trackers_with_overlapping_ids_reach_every_output_over_dds(tiny_checkpoint: Path) -> None:
    """Catches: output ids derived from the source id alone (three of six tracks in the cloud, duplicate_output_id
    counting up) and markers named by the bare id (the trackers' people overwrite each other in RViz)."""
    predictor, peer, executor = predictor_and_peer(tiny_checkpoint, "stgnit_test_identity")
    clouds: list[PointCloud2] = []
    paths: list[MarkerArray] = []
    peer.create_subscription(PointCloud2, "predicted_points", clouds.append, NAV2_SENSOR_QOS)
    peer.create_subscription(MarkerArray, "predicted_paths", paths.append, 10)
    tracker = peer.create_publisher(MarkerArray, "tracks", 10)
    last = [0.0]
    start = time.monotonic()

    def publish() -> None:  # a 10 Hz tracker message with both trackers' people
        if time.monotonic() - last[0] >= 0.1:
            last[0] = time.monotonic()
            tracker.publish(two_trackers(peer.get_clock().now().nanoseconds, time.monotonic() - start))

    try:
        assert spin_until(executor, lambda: any(c.width > 0 and len(set(cloud_points(c)["track_id"].tolist())) == 6
                                                for c in clouds), 20.0, publish)
        first = next(i for i, c in enumerate(clouds) if len(set(cloud_points(c)["track_id"].tolist())) == 6)
        n_ticks = len(clouds)
        assert spin_until(executor, lambda: len(clouds) >= n_ticks + 8, 10.0, publish)
        held = [c for c in clouds[first:] if len(set(cloud_points(c)["track_id"].tolist())) == 6]
        assert len(held) == len(clouds[first:]), [len(set(cloud_points(c)["track_id"].tolist())) for c in clouds[first:]]
        full = next(i for i, m in enumerate(paths) if drawn(m) == SIX)
        assert all(drawn(m) == SIX for m in paths[full:]), [sorted(drawn(m)) for m in paths[full:]]  # every one after
        assert len(paths) - full >= 8
        ids_per_cloud = {tuple(sorted(set(cloud_points(c)["track_id"].tolist()))) for c in held}
        assert len(ids_per_cloud) == 1  # the same six output ids in every cloud: stable for the tracks' lifetime
        assert predictor.service.dropped.get("duplicate_output_id", 0) == 0
        values = {kv.key: kv.value for kv in predictor.diagnostics().status[0].values}
        assert "dropped: duplicate_output_id" not in values and values["tracks predicted"] in ("6", "0")
    finally:
        executor.shutdown()
        peer.destroy_node()
        predictor.destroy_node()


def make_service(checkpoint: Path) -> tuple[PredictionService, PredictorCallbacks]:
    service = PredictionService.from_config(ServiceConfig(model_path=str(checkpoint)), log=lambda level, text: None)
    return service, PredictorCallbacks(service)


def test_each_output_names_its_source_and_the_cloud_ids_are_unique(tiny_checkpoint: Path) -> None:
    """The same two trackers through the node's callbacks: six model paths per mode namespace pair, six distinct
    cloud ids mapping one to one to the six (namespace, id) keys, nothing counted as a duplicate."""
    service, cb = make_service(tiny_checkpoint)
    out = None
    ids_of: dict[tuple[str, int], set[int]] = {}
    kinds: dict[tuple[str, int], set[str]] = {}
    for k in range(10):
        t = START + k * PERIOD
        cb.on_tracks(two_trackers(t), t)
        out = cb.on_tick(t + DELAY)
        r = out[0]
        for key, out_id in zip(r.keys, r.output_ids.tolist()):
            ids_of.setdefault(key, set()).add(out_id)
            kinds.setdefault(key, set()).add("model")
        for key, out_id in zip(zip(r.fallback_namespaces.tolist(), r.fallback_ids.tolist()), r.fallback_output_ids.tolist()):
            ids_of.setdefault(key, set()).add(out_id)
            kinds.setdefault(key, set()).add("fallback")
    assert all(len(v) == 1 for v in ids_of.values()), ids_of  # one output id per track, fallback first or model
    assert all(v == {"model", "fallback"} for v in kinds.values())  # each went from a fallback to the model
    result, markers, cloud = out
    assert sorted(result.keys) == [(ns, i) for ns in ("front", "rear") for i in (1, 2, 3)]
    assert len(set(result.output_ids.tolist())) == 6
    drawn = path_markers_by_source(markers)
    assert {(ns, i) for ns, i, _ in drawn} == set(result.keys) and {k for *_, k in drawn} == {0, 1, 2}
    pts = cloud_points(cloud)
    assert set(pts["track_id"].tolist()) == set(result.output_ids.tolist())
    assert service.dropped.get("duplicate_output_id", 0) == 0
    # a real duplicate, the same (namespace, id) twice in one message, is counted (the later marker wins)
    msg = two_trackers(START + 10 * PERIOD)
    msg.markers.append(msg.markers[0])
    cb.on_tracks(msg, START + 10 * PERIOD)
    assert service.skipped["duplicate_marker"] == 1


def test_an_ended_track_id_is_not_given_to_another_person_within_the_horizon(tiny_checkpoint: Path) -> None:
    """Catches: output ids reused when the tracker reuses its id for a new person (the planner's copy of the old
    prediction would be taken for the new person): after a DELETE, the tracker's id 1 is a new person with a new
    output id; over a churn of short tracks no output id comes back within the cloud's lifetime horizon."""
    service, cb = make_service(tiny_checkpoint)
    horizon_ns = round(T_PRED * STEP_S * 1e9) + round(2.5 * PERIOD)  # the furthest prediction plus the markers' lifetime
    last_seen: dict[int, int] = {}
    owner: dict[int, tuple[str, int, int]] = {}  # output id -> (namespace, source id, generation)
    generation = {1: 0, 2: 0}
    t = START
    for k in range(60):
        t = START + k * PERIOD
        if k % 6 == 5:  # every 2.4 s the tracker ends its track 1 and gives id 1 to a new person elsewhere
            ended = Marker(ns="people", id=1, action=Marker.DELETE)
            cb.on_tracks(MarkerArray(markers=[ended]), t)
            generation[1] += 1
        ids = np.array([1, 2])
        pos = np.array([[0.5 * (k % 6) + 10 * generation[1], 0.0], [0.5 * k, 4.0]])
        service.ingest_tracks(TrackUpdate.observations(ids, pos, t, "map", "people"), t)
        result = service.tick(t + DELAY)
        keys = list(zip(result.namespaces.tolist(), result.ids.tolist())) + list(
            zip(result.fallback_namespaces.tolist(), result.fallback_ids.tolist()))
        outs = np.concatenate([result.output_ids, result.fallback_output_ids]).tolist()
        assert len(set(outs)) == len(outs)
        for (ns, src), out_id in zip(keys, outs):
            who = (ns, src, generation[src])
            if out_id in owner and owner[out_id] != who:
                assert t - last_seen[out_id] >= horizon_ns, (out_id, owner[out_id], who)
            owner[out_id] = who
            last_seen[out_id] = t
    people_1 = {out_id for out_id, who in owner.items() if who[1] == 1}
    assert len(people_1) == generation[1] + 1  # each person under the tracker's id 1 got an output id of its own
    assert len({out_id for out_id, who in owner.items() if who[1] == 2}) == 1  # the long track kept one id


@pytest.mark.parametrize("run", range(3))
def test_walkers_stay_in_the_outputs_during_a_fresh_namespace_flood(tiny_checkpoint: Path, run: int) -> None:
    """A flood of 300 junk markers per message at 30 Hz, each message in a namespace never seen before and with
    ids 0-299 (overlapping the walkers' 1-6), beside six walkers (namespace ``people``, ids 1-6, 10 Hz) for 8 s
    (fixed seed; the same flood three times): after 4 s, all six walkers are in at least 90 % of the outputs
    (the cloud, by their output ids, and the markers, by source namespace and id).

    Catches: made-up namespaces each counting as a tracker in the per-namespace share (the walkers' namespace
    went over its share and was evicted: 0 of 10 outputs), and output ids taken from the source id (junk id 3
    of namespace junk17 shares the walkers' cloud id 3)."""
    service, cb = make_service(tiny_checkpoint)
    service.reconfigure({"max_predicted_tracks": 100})
    rng = np.random.default_rng(0)
    walkers = np.arange(1, 7)
    junk_state = {"k": 0, "last": START - 100_000_000}
    outputs = []
    t = START
    next_tick = START + DELAY
    while t < START + 8_000_000_000:
        t += 100_000_000
        while next_tick <= t:
            outputs.append((next_tick, cb.on_tick(next_tick)))
            next_tick += PERIOD
        for s in range(junk_state["last"] + 33_333_333, t + 1, 33_333_333):
            junk_state["k"] += 1
            pos = rng.uniform(-30.0, 30.0, (300, 2))
            service.ingest_tracks(TrackUpdate.observations(np.arange(300), pos, s, "map", f"junk{junk_state['k']}"), s)
            junk_state["last"] = s
        sec = (t - START) / 1e9
        xy = np.stack([0.9 * sec + 1.5 * walkers, 0.3 * sec - 1.2 * walkers], axis=1)
        cb.on_tracks(track_markers_message(walkers, xy, "map", t, "people"), t)
    late = [o for tick, o in outputs if tick >= START + 4_000_000_000]
    assert len(late) == 10

    def all_six(out) -> bool:
        result, markers, cloud = out
        mine = [k for k, (ns, _) in enumerate(result.keys) if ns == "people"]
        fb = [k for k, ns in enumerate(result.fallback_namespaces.tolist()) if ns == "people"]
        out_ids = set(result.output_ids[mine].tolist()) | set(result.fallback_output_ids[fb].tolist())
        ids = cloud_points(cloud)["track_id"]
        steps = round(ServiceConfig().cloud_horizon_s / STEP_S)  # one path (top mode) per track in the cloud
        in_cloud = len(out_ids) == 6 and all(int((ids == i).sum()) == steps for i in out_ids)  # theirs alone
        drawn = {i for ns, i, k in path_markers_by_source(markers) if ns == "people" and k == 0}
        drawn |= {m.id for m in markers.markers if m.ns == "stgnit/people/fallback" and m.action == Marker.ADD}
        return in_cloud and drawn == set(walkers.tolist())

    share = sum(all_six(o) for o in late) / len(late)
    print(f"run {run}: walkers in {share:.0%} of the outputs after 4 s; dropped {dict(service.dropped)}")
    assert share >= 0.9
    assert service.dropped.get("duplicate_output_id", 0) == 0
