"""Frames in the node: tracks in another frame are transformed with tf2 where ``tf2_ros`` imports (a ROS install);
without it, only ``global_frame`` is accepted and the node says why (the PyPI venv)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.ros.frames import NO_TF2, tf2_available
from stgnit_ros.ros.messages import track_markers_message
from stgnit_ros.ros.node import PredictorNode
from test.ros.test_node import Harness, model_override, spin_until, walkers

pytestmark = pytest.mark.usefixtures("rclpy_context")


def feeder(harness: Harness, frame: str):
    start, last = time.monotonic(), [0.0]

    def publish() -> None:  # a 10 Hz tracker of walkers 1 and 2 in ``frame``
        if time.monotonic() - last[0] < 0.1:
            return
        last[0] = time.monotonic()
        now = harness.node.get_clock().now().nanoseconds
        harness.tracks_reliable.publish(track_markers_message(np.array([1, 2]), walkers(time.monotonic() - start, [1, 2]), frame, now))

    return publish


@pytest.mark.skipif(not tf2_available(), reason="tf2_ros is not importable here (the PyPI ROS wheels have no tf2): "
                    "the tf2 lookup path runs only on a ROS install")
def test_tracks_in_odom_are_transformed_with_tf2(small_checkpoint: Path) -> None:
    from geometry_msgs.msg import TransformStamped
    from tf2_ros.static_transform_broadcaster import StaticTransformBroadcaster

    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    harness = Harness(predictor)
    try:
        tf = TransformStamped()
        tf.header.frame_id, tf.child_frame_id = "map", "odom"
        tf.transform.translation.x = 10.0
        tf.transform.rotation.z, tf.transform.rotation.w = math.sin(math.pi / 4), math.cos(math.pi / 4)  # 90 degrees
        broadcaster = StaticTransformBroadcaster(harness.node)
        broadcaster.sendTransform(tf)
        publish = feeder(harness, "odom")
        assert spin_until(harness.executor, lambda: any(harness.predicted_ids(m) == {1, 2} for m in harness.paths), 20.0, publish)
        msg = next(m for m in harness.paths if harness.predicted_ids(m) == {1, 2})
        assert all(m.header.frame_id == "map" for m in msg.markers)
        result = predictor.service.last_result
        history = result.history  # [T_OBS, S, 2] in map; odom (x, y) -> map (10 - y, x)
        # walkers(): odom x = 0.8 t + 2 id, y = -id + 0.1 t; at one stamp track 2 - track 1 = (2, -1) in odom, (1, 2) in map
        assert np.allclose(history[-1, 1] - history[-1, 0], [1.0, 2.0], atol=1e-6)
        step = np.nanmean(np.diff(history[:, 0], axis=0), axis=0)  # per 0.4 s: odom (0.32, 0.04) -> map (-0.04, 0.32)
        assert np.allclose(step, [-0.04, 0.32], atol=0.05)
        assert "frame_not_global" not in predictor.service.dropped and "no_transform" not in predictor.service.dropped
    finally:
        harness.close()


@pytest.mark.skipif(tf2_available(), reason="tf2_ros is importable: the tf2 path is tested instead")
def test_without_tf2_only_global_frame_is_accepted(small_checkpoint: Path, capfd: pytest.CaptureFixture) -> None:
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    harness = Harness(predictor)
    try:
        assert predictor.frame_lookup is None
        assert spin_until(harness.executor, lambda: harness.tracks_reliable.get_subscription_count() == 1, 10.0)
        publish = feeder(harness, "odom")
        assert spin_until(harness.executor, lambda: predictor.service.dropped.get("frame_not_global", 0) >= 10, 10.0, publish)
        assert spin_until(harness.executor, lambda: len(harness.diagnostics) >= 1, 3.0, publish)
        err = capfd.readouterr().err
        assert NO_TF2 in err  # said at configure, and again (throttled) once frames are dropped
        assert "'odom'" in err and "'map'" in err  # the service's warning names both frames
        assert predictor.service.last_result is None or len(predictor.service.last_result.ids) == 0
    finally:
        harness.close()
