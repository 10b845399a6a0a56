"""End to end over real DDS: the colcon-built ``predictor`` as a process, a test node feeding it."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.ros.messages import occupancy_grid_message, track_markers_message

PERIOD_S = 0.4


pytestmark = pytest.mark.usefixtures("rclpy_context")


def test_built_predictor_over_dds(colcon_install: Path, small_checkpoint: Path) -> None:
    node = Node("stgnit_e2e_feeder")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    map_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    map_pub = node.create_publisher(OccupancyGrid, "map", map_qos)
    tracks_pub = node.create_publisher(MarkerArray, "tracks", 10)
    paths: list[tuple[float, MarkerArray]] = []
    diagnostics: list[DiagnosticArray] = []
    node.create_subscription(MarkerArray, "predicted_paths", lambda m: paths.append((time.monotonic(), m)), 10)
    node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 10)
    occupied = np.zeros((100, 200), dtype=bool)
    occupied[60:62, :] = True
    map_pub.publish(occupancy_grid_message(OccupancyMap(occupied, 0.1, np.array([0.0, -4.0]), "map"), node.get_clock().now().nanoseconds))
    exe = colcon_install / "stgnit_ros" / "lib" / "stgnit_ros" / "predictor"  # what `ros2 run stgnit_ros predictor` starts
    command = f". {colcon_install}/setup.sh && exec {exe} --ros-args -p model_path:={small_checkpoint}"
    proc = subprocess.Popen(["bash", "-c", command], cwd=colcon_install.parent, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        while tracks_pub.get_subscription_count() == 0 and time.monotonic() < deadline and proc.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        assert tracks_pub.get_subscription_count() == 1, "the predictor never subscribed to tracks"
        start = time.monotonic()
        next_pub = start

        def wanted(msg: MarkerArray) -> bool:
            mode0 = [m for m in msg.markers if m.action == Marker.ADD and m.ns == "stgnit/mode0"]
            return {m.id for m in mode0} == {1, 2, 3} and all(len(m.points) == 12 for m in mode0)

        while time.monotonic() < start + 12 * PERIOD_S + 5.0 and not any(wanted(m) for _, m in paths):
            if time.monotonic() >= next_pub:  # a 10 Hz tracker
                t = time.monotonic() - start
                ids = np.array([1, 2, 3])
                pos = np.stack([0.8 * t + ids, np.full(3, -1.0) * ids], axis=1)
                tracks_pub.publish(track_markers_message(ids, pos, "map", node.get_clock().now().nanoseconds))
                next_pub += 0.1
            executor.spin_once(timeout_sec=0.02)
        hits = [(t, m) for t, m in paths if wanted(m)]
        assert hits, f"no predicted_paths with ids 1, 2, 3 ({len(paths)} messages)"
        assert hits[0][0] - start < 12 * PERIOD_S + 5.0
        modes = {m.ns for m in hits[0][1].markers if m.id == 2}
        assert modes == {"stgnit/mode0", "stgnit/mode1", "stgnit/mode2"}
        end = time.monotonic() + 3.0
        while time.monotonic() < end and not any(kv.key == "map" and kv.value.startswith("200x100") for d in diagnostics
                                                 for kv in d.status[0].values):
            executor.spin_once(timeout_sec=0.05)
        assert any(kv.key == "map" and kv.value.startswith("200x100") for d in diagnostics for kv in d.status[0].values)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            output, _ = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
        executor.shutdown()
        node.destroy_node()
    assert proc.returncode == 0, output[-3000:]
    assert "Traceback" not in output, output[-3000:]
