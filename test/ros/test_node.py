"""The rclpy node in-process: parameters, topics and QoS, predictions, bad input, sim time, remapping."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import ParameterType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.core.service import ServiceConfig
from stgnit_ros.ros.messages import ns_to_stamp, occupancy_grid_message, stamp_to_ns, track_markers_message
from stgnit_ros.ros.node import PredictorNode
from stgnit_ros.ros.parameters import runtime_tunable
from stgnit_ros.ros.path_markers import path_markers_to_arrays
from stgnit_ros.ros.point_cloud import cloud_points
from stgnit_ros.ros.qos import MAP_QOS

REPO = Path(__file__).resolve().parents[2]


pytestmark = pytest.mark.usefixtures("rclpy_context")


def model_override(checkpoint: Path, **more) -> list[Parameter]:
    params = [Parameter("model_path", Parameter.Type.STRING, str(checkpoint))]
    params += [Parameter(k, value=v) for k, v in more.items()]
    return params


def predictor_and_peer(checkpoint: Path, peer_name: str) -> tuple[PredictorNode, Node, SingleThreadedExecutor]:
    """A predictor on ``checkpoint``, a peer node ``peer_name`` in its namespace (topics meet), one executor for both."""
    predictor = PredictorNode(parameter_overrides=model_override(checkpoint))
    peer = Node(peer_name, namespace=predictor.get_namespace())
    executor = SingleThreadedExecutor()
    executor.add_node(predictor)
    executor.add_node(peer)
    return predictor, peer, executor


def spin_until(
    executor: SingleThreadedExecutor, done: Callable[[], bool], timeout_s: float, every: Callable[[], None] | None = None
) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if every is not None:
            every()
        executor.spin_once(timeout_sec=0.02)
        if done():
            return True
    return False


def walkers(t_s: float, ids: list[int]) -> np.ndarray:
    ids_arr = np.asarray(ids, dtype=float)
    return np.stack([0.8 * t_s + 2.0 * ids_arr, -ids_arr + 0.1 * t_s], axis=1)


class Harness:
    """A test node around one predictor: publishes tracks and a map, records the outputs.

    The harness node lives in the predictor's namespace (each test's own, ``test/ros/conftest.py``), so the relative
    topic names meet; :attr:`service_prefix` is where the predictor's services are.
    """

    def __init__(self, predictor: PredictorNode, prefix: str = "") -> None:
        self.node = Node("stgnit_test_harness", namespace=predictor.get_namespace())
        #: ``/<namespace>/stgnit_predictor``: prefix of the predictor's parameter and lifecycle services.
        self.service_prefix = predictor.get_fully_qualified_name()
        self.predictor = predictor
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(predictor)
        self.executor.add_node(self.node)
        best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.tracks_reliable = self.node.create_publisher(MarkerArray, prefix + "tracks", 10)
        self.tracks_best_effort = self.node.create_publisher(MarkerArray, prefix + "tracks", best_effort)
        self.map_pub = self.node.create_publisher(OccupancyGrid, prefix + "map", MAP_QOS)
        self.clock_pub = self.node.create_publisher(Clock, "/clock", 10)
        self.paths: list[MarkerArray] = []
        self.points: list[PointCloud2] = []
        self.diagnostics: list[DiagnosticArray] = []
        out_qos = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(MarkerArray, prefix + "predicted_paths", self.paths.append, out_qos)
        self.node.create_subscription(PointCloud2, prefix + "predicted_points", self.points.append, out_qos)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 10)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.predictor.destroy_node()

    def predicted_ids(self, msg: MarkerArray) -> set[int]:
        return {m.id for m in msg.markers if m.action == Marker.ADD and m.ns.startswith("stgnit/") and m.ns.endswith("/mode0")}



def tracker(harness: Harness) -> Callable[[], None]:
    """A 10 Hz tracker of walkers 1 and 2 on the harness's reliable publisher (call it while spinning)."""
    start, last = time.monotonic(), [0.0]

    def publish() -> None:
        if time.monotonic() - last[0] < 0.1:
            return
        last[0] = time.monotonic()
        now = harness.node.get_clock().now().nanoseconds
        harness.tracks_reliable.publish(track_markers_message(np.array([1, 2]), walkers(time.monotonic() - start, [1, 2]), "map", now))

    return publish

def test_parameters_are_declared_with_descriptions_ranges_and_defaults(small_checkpoint: Path, isolated_predictor_namespace: str) -> None:
    node = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    try:
        defaults = ServiceConfig(model_path=str(small_checkpoint))
        for f in fields(ServiceConfig):
            (desc,) = node.describe_parameters([f.name])
            assert desc.description, f.name
            assert desc.read_only == (f.name not in runtime_tunable()), f.name
            assert node.get_parameter(f.name).value == getattr(defaults, f.name), f.name
            if f.metadata["range"] is not None and desc.type == ParameterType.PARAMETER_DOUBLE:
                assert (desc.floating_point_range[0].from_value, desc.floating_point_range[0].to_value) == f.metadata["range"]
            if f.metadata["range"] is not None and desc.type == ParameterType.PARAMETER_INTEGER:
                assert (desc.integer_range[0].from_value, desc.integer_range[0].to_value) == f.metadata["range"]
        assert node.service.config == defaults
        assert node.get_name() == "stgnit_predictor"
        assert node.get_namespace() == isolated_predictor_namespace != "/"  # this test's own (test/ros/conftest.py)
    finally:
        node.destroy_node()


def test_params_file_is_loaded(small_checkpoint: Path, tmp_path: Path) -> None:
    text = (REPO / "config" / "predictor.yaml").read_text()
    text = text.replace("rate_hz: 2.5", "rate_hz: 1.25").replace('track_namespaces: ["*"]', 'track_namespaces: ["people", "walkers"]')
    text = text.replace('model_path: ""', f'model_path: "{small_checkpoint}"')
    params = tmp_path / "params.yaml"
    params.write_text(text)
    node = PredictorNode(cli_args=["--ros-args", "--params-file", str(params)])
    try:
        assert node.service.config.rate_hz == 1.25
        assert node.service.config.track_namespaces == ["people", "walkers"]
        assert node.timer.timer_period_ns == 800_000_000
    finally:
        node.destroy_node()


def test_startup_errors_are_clear(small_checkpoint: Path, tmp_path: Path) -> None:
    """A failed autostart configure leaves the node unconfigured with the reason (it does not exit)."""
    for overrides, reason in (([Parameter("model_path", value=str(tmp_path / "missing.pt"))], "does not exist"),
                              (model_override(small_checkpoint, rate_hz=50.0), "rate_hz")):
        node = PredictorNode(parameter_overrides=overrides)
        try:
            assert node.lifecycle_state == "unconfigured" and reason in node.configure_error
        finally:
            node.destroy_node()


def test_tracks_in_paths_and_points_out(small_checkpoint: Path) -> None:
    occupied = np.zeros((100, 200), dtype=bool)
    occupied[40:42, :] = True
    grid = OccupancyMap(occupied, 0.1, np.array([0.0, -6.0]), "map")
    harness = Harness(PredictorNode(parameter_overrides=model_override(small_checkpoint)))
    try:
        clock = harness.node.get_clock()
        harness.map_pub.publish(occupancy_grid_message(grid, clock.now().nanoseconds))  # latched: the node may see it later
        assert spin_until(harness.executor, lambda: harness.tracks_best_effort.get_subscription_count() == 1
                          and harness.tracks_reliable.get_subscription_count() == 1, 10.0)
        start = time.monotonic()
        last = [0.0]
        ids = [[1, 2], [3]]

        def publish() -> None:  # a 10 Hz tracker: 1 and 2 over a reliable publisher, 3 over a best-effort one
            if time.monotonic() - last[0] < 0.1:
                return
            last[0] = time.monotonic()
            t = clock.now().nanoseconds
            for pub, group in zip((harness.tracks_reliable, harness.tracks_best_effort), ids):
                if group:
                    pub.publish(track_markers_message(np.array(group), walkers(time.monotonic() - start, group), "map", t))

        assert spin_until(harness.executor, lambda: any(harness.predicted_ids(m) == {1, 2, 3} for m in harness.paths), 15.0, publish)
        msg = next(m for m in harness.paths if harness.predicted_ids(m) == {1, 2, 3})
        arrays = path_markers_to_arrays(msg)
        assert set(arrays) == {(k, i) for k in range(3) for i in (1, 2, 3)}
        assert all(a.shape == (12, 2) and np.isfinite(a).all() for a in arrays.values())
        assert all(m.header.frame_id == "map" for m in msg.markers)
        assert harness.predictor.service.map is not None and harness.predictor.service.map.frame_id == "map"
        stamps = np.array([stamp_to_ns(m.markers[0].header.stamp) for m in harness.paths if m.markers])
        gaps = np.diff(stamps)
        # on the timer's exact 0.4 s grid; a loaded machine may run a tick late and skip a step: whole multiples, counted
        assert (gaps > 0).all() and (gaps % 400_000_000 == 0).all(), gaps
        print(f"{int((gaps // 400_000_000 - 1).sum())} skipped steps in {len(gaps)} gaps")
        assert spin_until(harness.executor, lambda: any(c.width == 3 * 3 for c in harness.points), 3.0, publish)  # top1, 1.2 s
        cloud = next(c for c in harness.points if c.width == 3 * 3)
        assert len(set(cloud_points(cloud)["track_id"].tolist())) == 3  # output ids (core/output_ids.py)

        ids[1] = []  # track 3 disappears: its paths are deleted at the next tick
        n_before = len(harness.paths)

        def model_deletes(p: MarkerArray) -> set[tuple[str, int]]:
            return {(m.ns, m.id) for m in p.markers if m.action == Marker.DELETE and "/mode" in m.ns}

        assert spin_until(harness.executor, lambda: any(
            model_deletes(p) == {(f"stgnit/people/mode{k}", 3) for k in range(3)} for p in harness.paths[n_before:]), 5.0, publish)
        assert spin_until(harness.executor, lambda: len(harness.diagnostics) > 0, 3.0, publish)
        values = {kv.key: kv.value for kv in harness.diagnostics[-1].status[0].values}
        assert {"tracks held", "tracks predicted", "tracks waiting for the condition", "obstacle nodes used",
                "callback latency p50 (ms)", "callback latency p99 (ms)", "deadline misses"} <= set(values)
        assert harness.predictor.service.dropped == {}
    finally:
        harness.close()


def test_bad_messages_never_stop_the_node(small_checkpoint: Path) -> None:
    harness = Harness(PredictorNode(parameter_overrides=model_override(small_checkpoint)))
    try:
        assert spin_until(harness.executor, lambda: harness.tracks_reliable.get_subscription_count() == 1, 10.0)
        now = harness.node.get_clock().now().nanoseconds
        bad_tracks = track_markers_message(np.array([1, 2]), np.array([[np.nan, 0.0], [np.inf, 1.0]]), "map", now)
        unknown = track_markers_message(np.array([5]), np.array([[0.0, 0.0]]), "map", now)
        unknown.markers[0].action = 9
        bad_grid = occupancy_grid_message(OccupancyMap(np.zeros((10, 10), bool), 0.1, np.zeros(2), "map"), now)
        bad_grid.info.width = 11
        zero_res = occupancy_grid_message(OccupancyMap(np.zeros((10, 10), bool), 0.1, np.zeros(2), "map"), now)
        zero_res.info.resolution = 0.0
        for msg in (bad_tracks, MarkerArray(), unknown):
            harness.tracks_reliable.publish(msg)
        harness.map_pub.publish(bad_grid)
        expected = {"non_finite_position": 2, "empty_array": 1, "unknown_action": 1, "map_size_mismatch": 1}
        assert spin_until(harness.executor, lambda: harness.predictor.service.dropped == expected, 5.0)
        harness.map_pub.publish(zero_res)
        assert spin_until(harness.executor, lambda: harness.predictor.service.dropped.get("map_bad_resolution") == 1, 5.0)
        ticks = harness.predictor.service.ticks
        assert spin_until(harness.executor, lambda: harness.predictor.service.ticks >= ticks + 2, 3.0)  # still ticking
        assert spin_until(harness.executor, lambda: any(
            any(kv.key == "dropped: map_size_mismatch" for kv in d.status[0].values) for d in harness.diagnostics), 3.0)
        assert harness.predictor.service.map is None
    finally:
        harness.close()


def test_sim_time_and_a_clock_jumping_back(small_checkpoint: Path) -> None:
    node = PredictorNode(parameter_overrides=model_override(small_checkpoint) + [Parameter("use_sim_time", value=True)])
    harness = Harness(node)
    sim = [500_000_000_000]
    results = []
    original = node.callbacks.on_tick

    def recording_tick(tick_ns: int):
        out = original(tick_ns)
        results.append(out[0])
        return out

    node.callbacks.on_tick = recording_tick

    paced = [0.0]

    def advance() -> None:  # sim time runs 0.1 s per 30 ms wall (the node keeps up), a 10 Hz tracker stamps in sim time
        if time.monotonic() - paced[0] < 0.03:
            return
        paced[0] = time.monotonic()
        sim[0] += 100_000_000
        harness.clock_pub.publish(Clock(clock=ns_to_stamp(sim[0])))
        harness.tracks_reliable.publish(track_markers_message(np.array([7]), walkers(sim[0] / 1e9 - 500, [7]), "map", sim[0]))

    try:
        assert spin_until(harness.executor, lambda: harness.tracks_reliable.get_subscription_count() == 1, 10.0)
        assert spin_until(harness.executor, lambda: any(len(r.ids) for r in results), 20.0, advance)
        predicted = next(r for r in results if len(r.ids))
        assert abs(predicted.stamp_ns - sim[0]) < 2_000_000_000  # stamped in sim time, not wall time
        assert len(node.service.buffers) == 1
        n_before = len(results)
        sim[0] -= 60_000_000_000  # the bag loops
        assert spin_until(harness.executor, lambda: len(results) > n_before, 10.0, advance)
        assert len(results[n_before].ids) == 0  # history cleared: the track starts again
        assert spin_until(harness.executor, lambda: len(results[-1].ids) == 1, 20.0, advance)
    finally:
        harness.close()


def test_namespace_and_remapping(small_checkpoint: Path) -> None:
    node = PredictorNode(
        parameter_overrides=model_override(small_checkpoint),
        cli_args=["--ros-args", "-r", "__ns:=/robot1", "-r", "tracks:=/my_tracker/markers"],
    )
    try:
        subs = {sub.topic_name for sub in node.subscriptions}
        pubs = {pub.topic_name for pub in node.publishers}
        assert {"/my_tracker/markers", "/robot1/map"} <= subs
        assert {"/robot1/predicted_paths", "/robot1/predicted_points", "/diagnostics"} <= pubs
        (info,) = [i for i in node.get_subscriptions_info_by_topic("/my_tracker/markers") if i.node_name == "stgnit_predictor"]
        assert info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
        (info,) = [i for i in node.get_subscriptions_info_by_topic("/robot1/map") if i.node_name == "stgnit_predictor"]
        assert info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL and info.qos_profile.depth in (1, 0)
    finally:
        node.destroy_node()


def test_a_rate_that_is_not_a_whole_number_of_steps(small_checkpoint: Path) -> None:
    """rate_hz = 3: a tick every 1/3 s; each still predicts with the eight 0.4 s steps that end at it."""
    harness = Harness(PredictorNode(parameter_overrides=model_override(small_checkpoint, rate_hz=3.0)))
    try:
        assert harness.predictor.timer.timer_period_ns == 333_333_333
        publish = tracker(harness)

        service = harness.predictor.service

        def full() -> bool:  # 8 observed 0.4 s steps, ending 1/3 s apart
            r = service.last_result
            return r is not None and len(r.ids) == 2 and np.isfinite(r.history).all()

        assert spin_until(harness.executor, full, 15.0, publish)
        stamps = np.array([stamp_to_ns(c.header.stamp) for c in harness.points])
        gaps = np.diff(stamps)
        assert (gaps > 0).all() and (gaps % 333_333_333 == 0).all(), gaps
        assert service.last_result.history.shape[0] == 8
        assert any(harness.predicted_ids(m) == {1, 2} for m in harness.paths)
    finally:
        harness.close()
