"""The PoseArray input (``tracks_poses``): the pose-index id convention, empty slots, and the node over DDS."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseArray

from stgnit_ros.ros.inputs import POSE_ARRAY_NAMESPACE, POSES_TOPIC, pose_array_message, track_update_from_pose_array
from stgnit_ros.ros.node import PredictorNode
from stgnit_ros.ros.qos import TRACKS_QOS
from test.ros.test_node import Harness, model_override, spin_until, walkers

S = 1_000_000_000


def test_pose_index_is_the_track_id_and_nan_slots_end_their_track() -> None:
    """Pose ``i`` -> key ``(pose_array, i)`` at the array's stamp and frame; a NaN slot is no observation and ends
    that slot's track. Catches ids taken from a running count (they would shift past a gap) and a NaN stored as a
    position (it would be dropped as bad input, the track kept alive)."""
    xy = np.array([[1.0, 2.0], [np.nan, np.nan], [3.0, -4.0]])
    update = track_update_from_pose_array(pose_array_message(xy, "odom", 5 * S))
    assert update.keys == [(POSE_ARRAY_NAMESPACE, 0), (POSE_ARRAY_NAMESPACE, 2)]
    np.testing.assert_array_equal(update.positions, [[1.0, 2.0], [3.0, -4.0]])
    assert update.stamps_ns.tolist() == [5 * S, 5 * S] and update.frame_ids == ["odom", "odom"]
    assert update.ended == [(POSE_ARRAY_NAMESPACE, 1)]
    empty = track_update_from_pose_array(pose_array_message(np.zeros((0, 2)), "map", S))
    assert empty.keys == [] and empty.ended == [] and not empty.dropped


pytestmark = pytest.mark.usefixtures("rclpy_context")


def mode0_ids(msg) -> set[int]:
    """Track ids with a first-mode model path in a ``predicted_paths`` message (``stgnit/.../mode0`` namespaces)."""
    from visualization_msgs.msg import Marker

    return {m.id for m in msg.markers if m.action == Marker.ADD and m.ns.startswith("stgnit/") and m.ns.endswith("mode0")}


def test_a_pose_array_tracker_is_predicted_over_dds(small_checkpoint: Path) -> None:
    """Two walkers at slots 0 and 1 of a 10 Hz PoseArray on ``tracks_poses`` (best effort, as the node subscribes):
    both predicted with their slot ids; then slot 0 empties (NaN) and its track ends, while slot 1 goes on. Catches a
    node that does not subscribe the PoseArray topic, or keeps a slot's track after it emptied."""
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    harness = Harness(predictor)
    pub = harness.node.create_publisher(PoseArray, POSES_TOPIC, TRACKS_QOS)
    try:
        assert spin_until(harness.executor, lambda: pub.get_subscription_count() == 1, 10.0)
        start, last, gone = time.monotonic(), [0.0], [False]

        def publish() -> None:
            if time.monotonic() - last[0] < 0.1:
                return
            last[0] = time.monotonic()
            xy = walkers(time.monotonic() - start, [1, 2])
            if gone[0]:
                xy[0] = np.nan
            pub.publish(pose_array_message(xy, "map", harness.node.get_clock().now().nanoseconds))

        assert spin_until(harness.executor, lambda: any(mode0_ids(m) == {0, 1} for m in harness.paths), 20.0,
                          publish)
        key0, key1 = (POSE_ARRAY_NAMESPACE, 0), (POSE_ARRAY_NAMESPACE, 1)
        assert (predictor.service.buffers.find([key0, key1]) >= 0).all()
        gone[0] = True
        assert spin_until(harness.executor, lambda: predictor.service.buffers.find([key0])[0] < 0, 5.0, publish)
        assert predictor.service.buffers.find([key1])[0] >= 0
        n = len(harness.paths)
        assert spin_until(harness.executor, lambda: any(mode0_ids(m) == {1} for m in harness.paths[n:]), 10.0,
                          publish)
    finally:
        harness.close()
