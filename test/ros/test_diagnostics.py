"""/diagnostics over real DDS shows every counter of the service, its problems (WARN), the clock and the lifecycle state.

Correct with and without tf2_ros importable: a track in ``odom`` with no ``map <- odom`` transform is
``frame_not_global`` where the node has no transform source (tf2_ros missing) and ``no_transform`` where it has one
(tf2_ros on a ROS install, or the injected ``TfBuffer`` seam, which runs that case here too).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from stgnit_ros.core.health import EXPLAINED
from stgnit_ros.core.tf_buffer import TfBuffer
from stgnit_ros.ros.frames import NO_TF2, tf2_available
from stgnit_ros.ros.input_subscriptions import LOST_TRACKS, LOST_TRACKS_RMW
from stgnit_ros.ros.messages import track_markers_message
from stgnit_ros.ros.node import MAP_DISCARDED, PredictorNode
from test.ros.test_node import Harness, model_override, spin_until, walkers

pytestmark = pytest.mark.usefixtures("rclpy_context")


def values_of(d) -> dict[str, str]:
    return {kv.key: kv.value for kv in d.status[0].values}


@pytest.mark.parametrize("source", ["installed", "injected"])
def test_diagnostics_show_every_counter_and_problem(small_checkpoint: Path, source: str) -> None:
    """``installed``: whatever this environment has (tf2 or not); ``injected``: a transform source without the
    ``odom`` frame, as tf2 without that transform. Catches a report that hard-codes either environment, and a
    missing tf2 that is not WARN."""
    injected = TfBuffer(tolerance_s=0.0) if source == "injected" else None
    has_source = injected is not None or tf2_available()
    frame_reason = "no_transform" if has_source else "frame_not_global"
    predictor = PredictorNode(transform_source=injected, parameter_overrides=model_override(small_checkpoint, max_tracks=2))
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
        expected = {"refused_new_track", "non_finite_position", frame_reason}
        assert expected <= set(predictor.service.dropped), dict(predictor.service.dropped)
        assert ({"frame_not_global", "no_transform"} - {frame_reason}).isdisjoint(predictor.service.dropped)
        assert any(k.startswith("stamp_too") for k in predictor.service.dropped), dict(predictor.service.dropped)
        # a report while the problems are new: WARN, the service's explanation in the message
        assert any(d.status[0].level == DiagnosticStatus.WARN and EXPLAINED[frame_reason] in d.status[0].message
                   and EXPLAINED["refused_new_track"] in d.status[0].message for d in harness.diagnostics), \
            [d.status[0].message for d in harness.diagnostics]
        # without any transform source the node says so in every report while configured (WARN), not only in a log line
        assert all((NO_TF2 in d.status[0].message) != has_source for d in harness.diagnostics)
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
        assert values[f"skipped: {MAP_DISCARDED}"] == "0"  # the map worker's count of maps dropped at deactivate
        assert values["lifecycle state"] == "active"
        assert values["clock"] == "OK: system time"
        assert values["global frame"] == "map"
        assert values["frames"] == ("TfBuffer" if injected is not None else "tf2" if has_source else NO_TF2)
        assert {"tracks held", "tracks predicted", "deadline misses", "missed ticks", "map"} <= set(values)
    finally:
        harness.close()
