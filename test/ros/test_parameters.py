"""Live tuning over real DDS (a ``SetParameters`` client, as ``ros2 param set``), read-only and range checks,
integers for floats, and unknown names in a params file."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import SetParameters
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.ros.messages import track_markers_message
from stgnit_ros.ros.node import PredictorNode
from stgnit_ros.ros.parameters import parameter_overrides
from test.ros.test_node import REPO, Harness, model_override, spin_until, walkers

pytestmark = pytest.mark.usefixtures("rclpy_context")


class ParamClient:
    """``ros2 param set`` in miniature: the predictor's ``set_parameters`` service from the harness node."""

    def __init__(self, harness: Harness) -> None:
        self.harness = harness
        self.client = harness.node.create_client(SetParameters, f"{harness.service_prefix}/set_parameters")
        assert spin_until(harness.executor, self.client.service_is_ready, 10.0)

    def set(self, name: str, value, every=None):
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        future = self.client.call_async(request)
        assert spin_until(self.harness.executor, future.done, 10.0, every)
        (result,) = future.result().results
        return result


def modes_of(msg: MarkerArray, track_ids: set[int]) -> set[str]:
    return {m.ns for m in msg.markers if m.action == Marker.ADD and m.id in track_ids and m.ns.startswith("stgnit/people/mode")}


def test_live_tuning_over_dds(small_checkpoint: Path) -> None:
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    harness = Harness(predictor)
    try:
        params = ParamClient(harness)
        start, last = time.monotonic(), [0.0]

        def publish() -> None:  # a 10 Hz tracker of walkers 1 and 2
            if time.monotonic() - last[0] < 0.1:
                return
            last[0] = time.monotonic()
            now = harness.node.get_clock().now().nanoseconds
            harness.tracks_reliable.publish(track_markers_message(np.array([1, 2]), walkers(time.monotonic() - start, [1, 2]), "map", now))

        three = {f"stgnit/people/mode{k}" for k in range(3)}
        assert spin_until(harness.executor, lambda: any(modes_of(m, {1, 2}) == three for m in harness.paths), 15.0, publish)

        result = params.set("num_modes", 1, publish)
        assert result.successful, result.reason
        assert predictor.get_parameter("num_modes").value == 1 and predictor.service.config.num_modes == 1
        n = len(harness.paths)
        assert spin_until(harness.executor, lambda: any(
            harness.predicted_ids(m) == {1, 2} and modes_of(m, {1, 2}) == {"stgnit/people/mode0"} for m in harness.paths[n:]), 5.0, publish)
        n_points = len(harness.points)
        assert spin_until(harness.executor, lambda: any(c.width == 1 * 2 * 3 for c in harness.points[n_points:]), 5.0, publish)  # 1.2 s

        # out of the declared range: rclpy's range check, reason names the parameter; nothing changes
        result = params.set("num_modes", 50, publish)
        assert not result.successful and "num_modes" in result.reason
        # within the declared range but more than the model predicts: the service refuses, with its reason
        result = params.set("num_modes", 5, publish)
        assert not result.successful and "num_modes" in result.reason, result.reason
        assert predictor.get_parameter("num_modes").value == 1 and predictor.service.config.num_modes == 1

        result = params.set("model_path", "/elsewhere.pt", publish)
        assert not result.successful and "read-only" in result.reason and "model_path" in result.reason
        result = params.set("rate_hz", 5.0, publish)
        assert not result.successful and "read-only" in result.reason

        result = params.set("obstacle_distance", 1, publish)  # an integer for a float: taken as 1.0
        assert result.successful, result.reason
        assert predictor.get_parameter("obstacle_distance").type_ == Parameter.Type.DOUBLE
        assert predictor.service.config.obstacle_distance == 1.0

        result = params.set("use_sim_time", True, publish)  # refused while active (documented)
        assert not result.successful and "deactivate" in result.reason
        assert predictor.get_clock().ros_time_is_active is False
    finally:
        harness.close()


def test_tunables_are_dynamic_and_the_rest_read_only(small_checkpoint: Path) -> None:
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    try:
        from stgnit_ros.core.service import ServiceConfig

        tunable = ServiceConfig.RUNTIME_TUNABLE
        for name in ("num_modes", "use_obstacles", "obstacle_distance", "stale_timeout_s", "track_namespaces"):
            assert name in tunable
        for name in ("model_path", "device", "rate_hz", "inference_threads", "backend", "max_tracks", "autostart"):
            (desc,) = predictor.describe_parameters([name])
            assert desc.read_only, name
        for name in tunable:
            (desc,) = predictor.describe_parameters([name])
            assert not desc.read_only, name
        result = predictor.set_parameters([Parameter("use_obstacles", value=False)])[0]
        assert result.successful and predictor.service.config.use_obstacles is False
        result = predictor.set_parameters([Parameter("track_namespaces", value=["people"])])[0]
        assert result.successful and predictor.service.config.track_namespaces == ["people"]
    finally:
        predictor.destroy_node()


def test_params_file_typo_and_integer_for_float(small_checkpoint: Path, tmp_path: Path, capfd: pytest.CaptureFixture) -> None:
    text = (REPO / "config" / "predictor.yaml").read_text()
    text = text.replace('model_path: ""', f'model_path: "{small_checkpoint}"')
    assert "rate_hz: 2.5" in text and "obstacle_distance: 0.8" in text
    text = text.replace("rate_hz: 2.5", "rate_hz: 5").replace("obstacle_distance: 0.8", "obstacle_distnace: 1.2")
    params = tmp_path / "params.yaml"
    params.write_text(text)
    predictor = PredictorNode(cli_args=["--ros-args", "--params-file", str(params)])
    harness = Harness(predictor)
    try:
        assert predictor.get_parameter("rate_hz").type_ == Parameter.Type.DOUBLE  # `rate_hz: 5` accepted as 5.0
        assert predictor.service.config.rate_hz == 5.0 and predictor.timer.timer_period_ns == 200_000_000
        (desc,) = predictor.describe_parameters(["rate_hz"])
        assert desc.type == ParameterType.PARAMETER_DOUBLE
        assert predictor.service.config.obstacle_distance == 0.8  # the misspelt value is not used...
        assert predictor.unknown_parameters == ["obstacle_distnace (did you mean obstacle_distance?)"]
        assert "unknown parameters ignored: obstacle_distnace (did you mean obstacle_distance?)" in capfd.readouterr().err
        assert spin_until(harness.executor, lambda: any(  # ...and it stays visible in /diagnostics
            d.status[0].level == DiagnosticStatus.WARN and "obstacle_distnace" in d.status[0].message for d in harness.diagnostics), 5.0)
    finally:
        harness.close()


def test_a_bad_override_fails_configure_with_its_reason(small_checkpoint: Path) -> None:
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint, num_modes="three", autostart=False))
    try:
        assert predictor.get_parameter("num_modes").value == 3  # declared with its default, so the node still comes up
        assert predictor.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert "num_modes" in predictor.configure_error and "three" in predictor.configure_error
        assert predictor.service is None
    finally:
        predictor.destroy_node()


def test_use_sim_time_switched_while_inactive(small_checkpoint: Path) -> None:
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    try:
        assert predictor.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        result = predictor.set_parameters([Parameter("use_sim_time", value=True)])[0]
        assert result.successful, result.reason
        assert predictor.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert predictor.get_clock().ros_time_is_active  # the timer and the histories now run on /clock
        state = predictor.clock_state()
        assert state.level == 1 and "no clock" in state.text
    finally:
        predictor.destroy_node()


def test_rclpy_keeps_the_parameter_overrides_where_they_are_read() -> None:
    """Catches an rclpy release that moves or reshapes ``Node._parameter_overrides`` (rclpy has no public accessor):
    ``parameter_overrides`` must then fail loudly, not read no overrides and start the node on defaults."""
    import rclpy

    node = rclpy.create_node("overrides_probe", parameter_overrides=[Parameter("probe_value", value=3)])
    try:
        got = parameter_overrides(node)
        assert set(got) >= {"probe_value"} and got["probe_value"].value == 3
        assert not node.has_parameter("probe_value")  # an override only, undeclared
    finally:
        node.destroy_node()

    class Moved:  # an rclpy node without the attribute
        pass

    with pytest.raises(RuntimeError, match="_parameter_overrides"):
        parameter_overrides(Moved())  # type: ignore[arg-type]

