"""The typed output ``predicted_people`` (``stgnit_msgs/PredictedPeople``, the repository's ``stgnit_msgs/``).

``make setup`` builds the interface package in the venv (``make msgs``); these tests receive it over DDS and check it
against the markers of the same tick. The node must also run where the package is not built: then no typed
output, a warning, ``/diagnostics`` says why and counts the ticks without it.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

from stgnit_ros.ros import typed_output
from stgnit_ros.ros.messages import stamp_to_ns, track_markers_message
from stgnit_ros.ros.path_markers import path_markers_by_source
from stgnit_ros.ros.point_cloud import cloud_points
from test.ros.test_costmap_source import spin_until
from test.ros.test_messages import CV_PATH, STILL_PATH, tick_result
from test.ros.test_node import predictor_and_peer

pytestmark = pytest.mark.usefixtures("rclpy_context")

TYPES, PROBLEM = typed_output.load_types()
#: Where the package must be built (CI runs make setup, which builds it): a missing build fails there instead of skipping.
needs_msgs = pytest.mark.skipif(TYPES is None and not os.environ.get("CI"), reason=f"stgnit_msgs not built: {PROBLEM}")


@needs_msgs
def test_predicted_people_message_carries_paths_time_step_probability_and_identity() -> None:
    """Catches: paths, modes or identities out of order, a wrong time step, headings that do not follow the path."""
    assert TYPES is not None, PROBLEM
    prob = np.array([[0.7, 0.4], [0.2, 0.35], [0.1, 0.25]])
    result = tick_result(probabilities=prob, fallback=[(21, "cv", CV_PATH, 0.0), (22, "stationary", STILL_PATH, 0.5)])
    result.output_ids = np.array([101, 102])
    result.fallback_output_ids = np.array([103, 104])
    msg = typed_output.predicted_people_message(result, TYPES)
    assert msg.header.frame_id == "map" and stamp_to_ns(msg.header.stamp) == result.stamp_ns
    people = {p.track_id: p for p in msg.people}
    assert sorted(people) == [101, 102, 103, 104]
    for col, (out_id, src) in enumerate(((101, 4), (102, 9))):
        p = people[out_id]
        assert (p.source_namespace, p.source_id, p.source) == ("people", src, 0) and len(p.paths) == 3
        for k, path in enumerate(p.paths):
            xy = np.array([[q.position.x, q.position.y] for q in path.path])
            np.testing.assert_allclose(xy, result.paths[k, :, col])
            assert (path.time_step.sec, path.time_step.nanosec) == (0, 400_000_000)
            assert np.isclose(path.probability, prob[k, col])
            yaw = [2 * np.arctan2(q.orientation.z, q.orientation.w) for q in path.path[1:]]
            heading = np.arctan2(*np.diff(xy, axis=0)[:, ::-1].T)
            np.testing.assert_allclose(np.cos(yaw), np.cos(heading), atol=1e-6)  # each pose faces along its step
    cv, still = people[103], people[104]
    assert (cv.source, still.source, still.radius) == (1, 2, 0.5) and len(cv.paths) == len(still.paths) == 1
    assert cv.paths[0].probability == 1.0
    assert all(q.orientation.w == 1.0 for q in still.paths[0].path)  # not moving: identity


@needs_msgs
def test_typed_output_over_dds_matches_the_markers_of_the_same_tick(tiny_checkpoint: Path) -> None:
    """Catches: the typed message not published, or published with other paths or ids than the markers and the cloud."""
    types = TYPES
    assert types is not None, PROBLEM
    predictor, peer, executor = predictor_and_peer(tiny_checkpoint, "stgnit_test_typed")
    people: list = []
    paths: list[MarkerArray] = []
    clouds: list[PointCloud2] = []
    peer.create_subscription(types["PredictedPeople"], "predicted_people", people.append, 10)
    peer.create_subscription(MarkerArray, "predicted_paths", paths.append, 10)
    peer.create_subscription(PointCloud2, "predicted_points", clouds.append, 10)
    tracker = peer.create_publisher(MarkerArray, "tracks", 10)
    start, last = time.monotonic(), [0.0]
    ids = np.array([1, 2, 3])

    def publish() -> None:
        if time.monotonic() - last[0] >= 0.1:
            last[0] = time.monotonic()
            t = time.monotonic() - start
            tracker.publish(track_markers_message(ids, np.stack([0.8 * t + 2.0 * ids, -1.0 * ids], 1), "map",
                                                  peer.get_clock().now().nanoseconds))

    def modelled(msg) -> bool:
        return sorted((p.source_namespace, p.source_id) for p in msg.people if p.source == 0) == [("people", 1), ("people", 2),
                                                                                                   ("people", 3)]

    try:
        assert spin_until(executor, lambda: any(modelled(m) for m in people), 20.0, publish)
        msg = next(m for m in people if modelled(m))
        stamp = stamp_to_ns(msg.header.stamp)
        assert spin_until(executor, lambda: any(m.markers and stamp_to_ns(m.markers[0].header.stamp) == stamp for m in paths)
                          and any(stamp_to_ns(c.header.stamp) == stamp for c in clouds), 3.0, publish)
        markers = next(m for m in paths if m.markers and stamp_to_ns(m.markers[0].header.stamp) == stamp)
        drawn = path_markers_by_source(markers)
        cloud_ids = set(cloud_points(next(c for c in clouds if stamp_to_ns(c.header.stamp) == stamp))["track_id"].tolist())
        for person in msg.people:
            assert person.track_id in cloud_ids and len(person.paths) == (3 if person.source == 0 else 1)
            for k, path in enumerate(person.paths if person.source == 0 else []):
                xy = np.array([[q.position.x, q.position.y] for q in path.path])
                np.testing.assert_allclose(xy, drawn[(person.source_namespace, person.source_id, k)], atol=1e-9)
                assert len(path.path) == 12 and path.time_step.nanosec == 400_000_000
        values = {kv.key: kv.value for kv in predictor.diagnostics().status[0].values}
        assert values["typed output"] == "predicted_people" and "skipped: predicted_people_unavailable" not in values
    finally:
        executor.shutdown()
        peer.destroy_node()
        predictor.destroy_node()


def test_the_node_runs_without_the_message_package(tiny_checkpoint: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Catches: a hard import of stgnit_msgs (a user's colcon build may build it separately, or not at all): the node
    configures, publishes markers and clouds, warns once and says in /diagnostics why there is no typed output."""
    monkeypatch.setitem(sys.modules, "stgnit_msgs", None)  # import stgnit_msgs raises ImportError
    monkeypatch.setitem(sys.modules, "stgnit_msgs.msg", None)
    predictor, peer, executor = predictor_and_peer(tiny_checkpoint, "stgnit_test_untyped")
    clouds: list[PointCloud2] = []
    peer.create_subscription(PointCloud2, "predicted_points", clouds.append, 10)
    tracker = peer.create_publisher(MarkerArray, "tracks", 10)
    last = [0.0]

    def publish() -> None:
        if time.monotonic() - last[0] >= 0.1:
            last[0] = time.monotonic()
            tracker.publish(track_markers_message(np.array([1]), np.array([[1.0, 2.0]]), "map", peer.get_clock().now().nanoseconds))

    try:
        assert predictor.lifecycle_state == "active" and predictor.outputs.people is None
        assert not [t for t, _ in predictor.get_publisher_names_and_types_by_node(predictor.get_name(), predictor.get_namespace())
                    if t.endswith("/predicted_people")]
        assert spin_until(executor, lambda: sum(c.width > 0 for c in clouds) >= 2, 10.0, publish)
        values = {kv.key: kv.value for kv in predictor.diagnostics().status[0].values}
        assert "stgnit_msgs is not built" in values["typed output"]
        assert int(values["skipped: predicted_people_unavailable"]) >= 2
    finally:
        executor.shutdown()
        peer.destroy_node()
        predictor.destroy_node()
