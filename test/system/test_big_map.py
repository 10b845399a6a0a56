"""A 4000 x 4000 cluttered map arriving while tracks flow over DDS does not stall the tick (issue 11 item 5):
the map is converted on the node's worker thread; the predicted-paths stamps (the ticks' scheduled times)
show no gap longer than 2 periods."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.ros.messages import occupancy_grid_message, stamp_to_ns, track_markers_message
from stgnit_ros.ros.node import PredictorNode
from test.ros.test_node import Harness, model_override, spin_until, walkers

pytestmark = pytest.mark.usefixtures("rclpy_context")

PERIOD_NS = 400_000_000


def test_big_map_does_not_stall_the_tick(small_checkpoint: Path) -> None:
    rng = np.random.default_rng(0)
    occupied = rng.random((4000, 4000)) < 0.6  # 9.6 million occupied cells of 5 cm (clutter): 250 000 pooled points
    grid = OccupancyMap(occupied, 0.05, np.array([-100.0, -100.0]), "map")
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    harness = Harness(predictor)
    try:
        big = occupancy_grid_message(grid, harness.node.get_clock().now().nanoseconds)
        start, last = time.monotonic(), [0.0]

        def publish() -> None:  # a 10 Hz tracker of three walkers
            if time.monotonic() - last[0] < 0.1:
                return
            last[0] = time.monotonic()
            now = harness.node.get_clock().now().nanoseconds
            ids = [1, 2, 3]
            harness.tracks_reliable.publish(track_markers_message(np.array(ids), walkers(time.monotonic() - start, ids), "map", now))

        assert spin_until(harness.executor, lambda: harness.tracks_reliable.get_subscription_count() == 1, 10.0)
        assert spin_until(harness.executor, lambda: any(harness.predicted_ids(m) == {1, 2, 3} for m in harness.paths), 15.0, publish)
        first = len(harness.paths)
        harness.map_pub.publish(big)
        assert spin_until(harness.executor, lambda: predictor.service.map is not None, 20.0, publish)
        assert predictor.service.map.occupied.shape == (4000, 4000)
        spin_until(harness.executor, lambda: False, 2.0, publish)  # and predicting with it
        stamps = np.array([stamp_to_ns(m.markers[0].header.stamp) for m in harness.paths[first - 1:] if m.markers])
        gaps = np.diff(stamps)
        assert len(gaps) >= 5
        assert gaps.max() <= 2 * PERIOD_NS, (gaps / 1e9).tolist()
        assert harness.predicted_ids(harness.paths[-1]) == {1, 2, 3}
        # every tick publishes a cloud stamped with its due time: the periods missing between them are the service's missed ticks
        spin_until(harness.executor, lambda: False, 0.3)
        cloud_stamps = np.array([stamp_to_ns(c.header.stamp) for c in harness.points])
        missed = int((np.diff(cloud_stamps) // PERIOD_NS - 1).sum())
        assert predictor.service.missed_ticks == missed
    finally:
        harness.close()
