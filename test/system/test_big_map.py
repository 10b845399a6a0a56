"""A 4000 x 4000 cluttered map arriving while tracks flow over DDS does not stall the tick: the map is converted on
the node's worker thread. Observed from the subscriber's side, on its own clock: the predicted paths keep arriving,
no gap between two arrivals longer than 2 periods, and the node's missed-tick counter agrees with the periods
missing between the arrivals (a deliberate 1.2 s stall of the executor included, so the counter has misses to count)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.ros.messages import occupancy_grid_message, track_markers_message
from stgnit_ros.ros.node import PredictorNode
from test.ros.test_node import Harness, model_override, spin_until, walkers

pytestmark = pytest.mark.usefixtures("rclpy_context")

PERIOD_S = 0.4


def test_big_map_does_not_stall_the_tick(small_checkpoint: Path) -> None:
    """Catches a conversion on the executor's thread (the arrivals stop for the seconds it takes) and a missed-tick
    counter that does not count the periods with no tick (the stall's 2 missing periods)."""
    rng = np.random.default_rng(0)
    occupied = rng.random((4000, 4000)) < 0.6  # 9.6 million occupied cells of 5 cm (clutter): 250 000 pooled points
    grid = OccupancyMap(occupied, 0.05, np.array([-100.0, -100.0]), "map")
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    harness = Harness(predictor)
    #: (the subscriber's monotonic clock at each predicted_points arrival, the node's missed ticks then)
    arrivals: list[tuple[float, int]] = []
    harness.node.create_subscription(PointCloud2, "predicted_points",
                                     lambda msg: arrivals.append((time.monotonic(), predictor.service.missed_ticks)), 20)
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
        first = len(arrivals)
        harness.map_pub.publish(big)
        assert spin_until(harness.executor, lambda: predictor.service.map is not None, 20.0, publish)
        assert predictor.service.map.occupied.shape == (4000, 4000)
        spin_until(harness.executor, lambda: False, 2.0, publish)  # and predicting with it
        during = np.array([t for t, _ in arrivals[first - 1:]])
        gaps = np.diff(during)
        assert len(gaps) >= 5
        assert gaps.max() <= 2 * PERIOD_S, gaps.tolist()  # the subscriber never waited 2 periods for the next tick
        assert harness.predicted_ids(harness.paths[-1]) == {1, 2, 3}

        # A stall of the executor (1.2 s: 3 periods with no tick) and 2 s more: the periods missing between the
        # arrivals, on the subscriber's clock, are the ticks the node counts as missed.
        before = len(arrivals)
        time.sleep(1.2)
        spin_until(harness.executor, lambda: False, 2.0, publish)
        spin_until(harness.executor, lambda: False, 0.3)  # the last one in flight arrives
        times = np.array([t for t, _ in arrivals[before - 1:]])
        # each arrival's period on the timer's grid (its phase from the median offset, so one late arrival at either end
        # does not shift the count)
        offset = np.median((times - times[0] + PERIOD_S / 2) % PERIOD_S - PERIOD_S / 2)
        slot = np.round((times - times[0] - offset) / PERIOD_S).astype(int)
        missing = int(slot[-1] - slot[0]) - (len(times) - 1)
        assert missing >= 2  # the stall is seen by the subscriber
        assert arrivals[-1][1] - arrivals[before - 1][1] == missing
    finally:
        harness.close()
