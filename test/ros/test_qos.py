"""The tracks subscription's QoS and the messages lost before its callback (node side), over real DDS."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from stgnit_ros.ros.input_subscriptions import LOST_TRACKS
from stgnit_ros.ros.messages import track_markers_message
from test.ros.test_node import predictor_and_peer, spin_until

pytestmark = pytest.mark.usefixtures("rclpy_context")


def test_messages_lost_before_the_callback_are_counted(small_checkpoint: Path) -> None:
    predictor, feeder, executor = predictor_and_peer(small_checkpoint, "stgnit_qos_feeder")
    pub = feeder.create_publisher(MarkerArray, "tracks", QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    received = [0]
    original = predictor.callbacks.on_track_update  # every tracks message the callback took, converted

    def counting(update, receive_ns):
        received[0] += 1
        original(update, receive_ns)

    predictor.callbacks.on_track_update = counting
    ids = np.arange(10)

    def message(k: int) -> MarkerArray:
        return track_markers_message(ids, np.stack([ids + 0.01 * k, ids * 0.0], axis=1), "map", feeder.get_clock().now().nanoseconds)

    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() == 1, 10.0)
        pub.publish(message(0))
        assert spin_until(executor, lambda: received[0] == 1, 5.0)
        for k in range(1, 101):  # a burst while the node's executor is busy elsewhere: its queue keeps the last 10
            pub.publish(message(k))
        time.sleep(0.3)
        spin_until(executor, lambda: False, 1.0)
        got = received[0] - 1
        assert 1 <= got <= 10
        assert predictor.service.dropped[LOST_TRACKS] == 100 - got  # every missing message counted, none twice
        values = {kv.key: kv.value for kv in predictor.diagnostics().status[0].values}
        assert values[f"dropped: {LOST_TRACKS}"] == str(100 - got)
    finally:
        executor.shutdown()
        feeder.destroy_node()
        predictor.destroy_node()
