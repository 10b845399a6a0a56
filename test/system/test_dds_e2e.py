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


def stop_process(proc: subprocess.Popen) -> str:
    """SIGINT the predictor process if it still runs (kill it after 20 s) and return its output."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        output, _ = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        output, _ = proc.communicate()
    return output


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
            mode0 = [m for m in msg.markers if m.action == Marker.ADD and m.ns == "stgnit/people/mode0"]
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
        assert modes == {"stgnit/people/mode0", "stgnit/people/mode1", "stgnit/people/mode2"}
        end = time.monotonic() + 3.0
        while time.monotonic() < end and not any(kv.key == "map" and kv.value.startswith("200x100") for d in diagnostics
                                                 for kv in d.status[0].values):
            executor.spin_once(timeout_sec=0.05)
        assert any(kv.key == "map" and kv.value.startswith("200x100") for d in diagnostics for kv in d.status[0].values)
    finally:
        output = stop_process(proc)
        executor.shutdown()
        node.destroy_node()
    assert proc.returncode == 0, output[-3000:]
    assert "Traceback" not in output, output[-3000:]


def test_built_predictor_driven_by_a_lifecycle_manager(colcon_install: Path, small_checkpoint: Path) -> None:
    """``autostart:=false``: the process waits; a manager in this process configures, activates, deactivates,
    cleans up and shuts it down over DDS (``lifecycle_msgs``), as nav2_lifecycle_manager does."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    node = Node("stgnit_e2e_manager")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    tracks_pub = node.create_publisher(MarkerArray, "tracks", 10)
    paths: list[MarkerArray] = []
    node.create_subscription(MarkerArray, "predicted_paths", paths.append, 10)
    change = node.create_client(ChangeState, "/stgnit_predictor/change_state")
    get = node.create_client(GetState, "/stgnit_predictor/get_state")
    exe = colcon_install / "stgnit_ros" / "lib" / "stgnit_ros" / "predictor"
    command = f". {colcon_install}/setup.sh && exec {exe} --ros-args -p model_path:={small_checkpoint} -p autostart:=false"
    proc = subprocess.Popen(["bash", "-c", command], cwd=colcon_install.parent, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    start = time.monotonic()
    next_pub = [start]

    def spin(seconds: float, done=lambda: False) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if time.monotonic() >= next_pub[0]:  # a 10 Hz tracker
                ids = np.array([1, 2, 3])
                pos = np.stack([0.8 * (time.monotonic() - start) + ids, -1.0 * ids], axis=1)
                tracks_pub.publish(track_markers_message(ids, pos, "map", node.get_clock().now().nanoseconds))
                next_pub[0] += 0.1
            executor.spin_once(timeout_sec=0.02)
            if done():
                return True
        return False

    def call(client, request):
        future = client.call_async(request)
        assert spin(60.0, future.done), "no answer from the lifecycle service"
        return future.result()

    def state() -> str:
        return call(get, GetState.Request()).current_state.label

    def transition(transition_id: int) -> bool:
        return call(change, ChangeState.Request(transition=Transition(id=transition_id))).success

    def predicted(msg: MarkerArray) -> bool:
        return {m.id for m in msg.markers if m.action == Marker.ADD and m.ns == "stgnit/people/mode0"} == {1, 2, 3}

    try:
        assert spin(60.0, lambda: change.service_is_ready() and get.service_is_ready()), "no lifecycle services"
        assert state() == "unconfigured"
        assert transition(Transition.TRANSITION_CONFIGURE) and state() == "inactive"
        spin(2.0)
        assert paths == []  # inactive: no output
        assert transition(Transition.TRANSITION_ACTIVATE) and state() == "active"
        assert spin(20.0, lambda: any(predicted(m) for m in paths)), f"no predictions ({len(paths)} messages)"
        assert transition(Transition.TRANSITION_DEACTIVATE) and state() == "inactive"
        spin(0.5)
        n = len(paths)
        spin(2.0)
        assert len(paths) == n  # output stopped
        assert transition(Transition.TRANSITION_CLEANUP) and state() == "unconfigured"
        assert transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        proc.wait(timeout=20)  # finalized: the process exits by itself
    finally:
        output = stop_process(proc)
        executor.shutdown()
        node.destroy_node()
    assert proc.returncode == 0, output[-3000:]
    assert "Traceback" not in output, output[-3000:]
