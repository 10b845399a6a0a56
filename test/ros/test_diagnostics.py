"""/diagnostics over real DDS shows every counter of the service, its problems (WARN), the clock and the lifecycle state."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from stgnit_ros.ros.messages import track_markers_message
from stgnit_ros.ros.node import LOST_TRACKS, LOST_TRACKS_RMW, PredictorNode
from test.ros.test_node import Harness, model_override, spin_until, walkers

pytestmark = pytest.mark.usefixtures("rclpy_context")


def values_of(d) -> dict[str, str]:
    return {kv.key: kv.value for kv in d.status[0].values}


def test_diagnostics_show_every_counter_and_problem(small_checkpoint: Path) -> None:
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint, max_tracks=2))
    harness = Harness(predictor)
    try:
        assert spin_until(harness.executor, lambda: harness.tracks_reliable.get_subscription_count() == 1, 10.0)
        start, last = time.monotonic(), [0.0]

        def publish() -> None:  # 10 Hz: two walkers, a third one over max_tracks, a NaN, a track in odom, a stale stamp
            if time.monotonic() - last[0] < 0.1:
                return
            last[0] = time.monotonic()
            now = harness.node.get_clock().now().nanoseconds
            t = time.monotonic() - start
            pub = harness.tracks_reliable
            pub.publish(track_markers_message(np.array([1, 2]), walkers(t, [1, 2]), "map", now))
            pub.publish(track_markers_message(np.array([3]), walkers(t, [3]), "map", now))
            pub.publish(track_markers_message(np.array([4]), np.array([[np.nan, 0.0]]), "map", now))
            pub.publish(track_markers_message(np.array([5]), walkers(t, [5]), "odom", now))
            pub.publish(track_markers_message(np.array([6]), walkers(t, [6]), "map", now - 5_000_000_000))

        spin_until(harness.executor, lambda: False, 3.0, publish)
        expected = {"refused_new_track", "non_finite_position", "frame_not_global"}
        assert expected <= set(predictor.service.dropped), dict(predictor.service.dropped)
        assert any(k.startswith("stamp_too") for k in predictor.service.dropped), dict(predictor.service.dropped)
        # a report while the problems are new: WARN, the service's explanation in the message
        assert any(d.status[0].level == DiagnosticStatus.WARN and "no transform source (tf2)" in d.status[0].message
                   and "max_tracks is full" in d.status[0].message for d in harness.diagnostics), \
            [d.status[0].message for d in harness.diagnostics]
        n = len(harness.diagnostics)
        assert spin_until(harness.executor, lambda: len(harness.diagnostics) >= n + 2, 5.0)  # input stopped: counts settle
        values = values_of(harness.diagnostics[-1])
        service = predictor.service
        for reason, count in service.dropped.items():
            assert values[f"dropped: {reason}"] == str(count), reason
        for reason, count in service.skipped.items():
            assert values[f"skipped: {reason}"] == str(count), reason
        assert values[f"dropped: {LOST_TRACKS}"] == str(service.dropped.get(LOST_TRACKS, 0))
        assert values[f"dropped: {LOST_TRACKS_RMW}"] == "0"
        assert values["lifecycle state"] == "active"
        assert values["clock"] == "OK: system time"
        assert values["global frame"] == "map"
        assert values["frames"].startswith("tf2") or "tf2_ros is not importable" in values["frames"]
        assert {"tracks held", "tracks predicted", "deadline misses", "missed ticks", "map"} <= set(values)
    finally:
        harness.close()
