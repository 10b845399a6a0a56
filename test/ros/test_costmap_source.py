"""``predicted_points`` over real DDS as a Nav2 costmap observation source subscribes to it.

Nav2's obstacle layer (and STVL) subscribe with sensor-data QoS (best effort, volatile,
keep last 50) through a tf2 message filter on the cloud's frame: the cloud must reach such a
subscriber, be in ``global_frame`` also when nobody is predicted, and carry the FLOAT32 ``x``,
``y``, ``z`` the observation buffer iterates. The cloud-shaping parameters are changed live
(``set_parameters``, as ``ros2 param set`` does) and the next clouds follow them.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2, PointField
from visualization_msgs.msg import MarkerArray

from stgnit_ros.ros.messages import stamp_to_ns, track_markers_message
from stgnit_ros.ros.point_cloud import cloud_points
from test.ros.test_node import predictor_and_peer

pytestmark = pytest.mark.usefixtures("rclpy_context")

#: What nav2_costmap_2d's ObstacleLayer subscribes observation sources with (nav2::qos::SensorDataQoS(50)).
NAV2_SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)


def spin_until(executor: SingleThreadedExecutor, done: Callable[[], bool], timeout_s: float, every: Callable[[], None]) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        every()
        executor.spin_once(timeout_sec=0.02)
        if done():
            return True
    return False


def test_cloud_reaches_a_nav2_style_subscriber_and_follows_live_shaping(tiny_checkpoint: Path) -> None:
    predictor, costmap, executor = predictor_and_peer(tiny_checkpoint, "stgnit_test_costmap")
    clouds: list[PointCloud2] = []
    paths: list[MarkerArray] = []
    costmap.create_subscription(PointCloud2, "predicted_points", clouds.append, NAV2_SENSOR_QOS)
    costmap.create_subscription(MarkerArray, "predicted_paths", paths.append, 10)
    tracker = costmap.create_publisher(MarkerArray, "tracks", 10)
    clock = costmap.get_clock()
    start, last = time.monotonic(), [0.0]
    ids = np.array([1, 2, 3])

    def publish() -> None:  # a 10 Hz tracker, three walkers in the global frame
        if time.monotonic() - last[0] >= 0.1:
            last[0] = time.monotonic()
            t = time.monotonic() - start
            xy = np.stack([0.8 * t + 2.0 * ids, -1.0 * ids + 0.1 * t], axis=1)
            tracker.publish(track_markers_message(ids, xy, "map", clock.now().nanoseconds))

    try:
        # nobody tracked yet: empty clouds, still in the global frame (tf message filters drop frame "")
        assert spin_until(executor, lambda: len(clouds) > 0, 10.0, lambda: None)
        empty = clouds[0]
        assert empty.width == 0 and empty.header.frame_id == "map" and empty.height == 1 and empty.is_dense
        xyz = [(f.name, f.offset, f.datatype) for f in empty.fields[:3]]
        assert xyz == [("x", 0, PointField.FLOAT32), ("y", 4, PointField.FLOAT32), ("z", 8, PointField.FLOAT32)]

        def predicted(cloud: PointCloud2) -> bool:
            pts = cloud_points(cloud)
            return len(set(pts["track_id"][pts["source"] == 0].tolist())) == 3

        assert spin_until(executor, lambda: any(predicted(c) for c in clouds), 15.0, publish)
        cloud = next(c for c in clouds if predicted(c))
        pts = cloud_points(cloud)
        assert cloud.header.frame_id == "map" and np.isfinite(pts["x"]).all() and (pts["z"] == 0.5).all()  # cloud_z_m
        # the costmap defaults: the near term of the top mode only (an obstacle layer marks every point as an obstacle now)
        assert set(pts["mode"][pts["source"] == 0].tolist()) == {0} and np.isclose(pts["t"].max(), 1.2)
        stamp = stamp_to_ns(cloud.header.stamp)  # the prediction stamp, shared with the paths of that tick
        assert spin_until(executor, lambda: any(m.markers and stamp_to_ns(m.markers[0].header.stamp) == stamp for m in paths),
                          3.0, publish)

        result = predictor.set_parameters([Parameter("cloud_modes", value="all"), Parameter("cloud_horizon_s", value=2.0)])
        assert all(r.successful for r in result), [r.reason for r in result]
        n_before = len(clouds)

        def shaped(c: PointCloud2) -> bool:
            p = cloud_points(c)
            model = p[p["source"] == 0]
            return len(model) > 0 and set(model["mode"].tolist()) == {0, 1, 2} and np.isclose(float(p["t"].max()), 2.0)

        assert spin_until(executor, lambda: any(shaped(c) for c in clouds[n_before:]), 5.0, publish)
        p = cloud_points(next(c for c in clouds[n_before:] if shaped(c)))
        assert len(set(p["track_id"][p["source"] == 0].tolist())) == 3 and len(p[p["source"] == 0]) == 3 * 3 * 5
        rejected = predictor.set_parameters([Parameter("cloud_modes", value="best")])
        assert not rejected[0].successful and "cloud_modes" in rejected[0].reason
    finally:
        executor.shutdown()
        costmap.destroy_node()
        predictor.destroy_node()
