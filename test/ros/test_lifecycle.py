"""The predictor as a managed node, driven over real DDS through the ``lifecycle_msgs`` services
(``ChangeState`` / ``GetState``) by a separate client node, as ``nav2_lifecycle_manager`` drives it."""

from __future__ import annotations

from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.parameter import Parameter

from stgnit_ros.ros.node import PredictorNode
from test.ros.test_node import Harness, model_override, spin_until, tracker

pytestmark = pytest.mark.usefixtures("rclpy_context")


class Manager:
    """A lifecycle manager in miniature: a client node calling the predictor's lifecycle services."""

    def __init__(self, harness: Harness, name: str | None = None) -> None:
        self.harness = harness
        name = harness.service_prefix if name is None else name
        self.change = harness.node.create_client(ChangeState, f"{name}/change_state")
        self.get = harness.node.create_client(GetState, f"{name}/get_state")
        assert spin_until(harness.executor, lambda: self.change.service_is_ready() and self.get.service_is_ready(), 10.0)

    def _call(self, client, request):
        future = client.call_async(request)
        assert spin_until(self.harness.executor, future.done, 30.0), "no answer from the lifecycle service"
        return future.result()

    def state(self) -> str:
        return self._call(self.get, GetState.Request()).current_state.label

    def transition(self, transition_id: int) -> bool:
        return self._call(self.change, ChangeState.Request(transition=Transition(id=transition_id))).success


@pytest.mark.slow  # seconds of training / export / DDS: `make test` runs it, `make test-fast` does not
def test_lifecycle_transitions_over_dds(small_checkpoint: Path) -> None:
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint) + [Parameter("autostart", value=False)])
    harness = Harness(predictor)
    try:
        manager = Manager(harness)
        assert manager.state() == "unconfigured"
        assert predictor.service is None
        assert spin_until(harness.executor, lambda: any(
            d.status[0].values and any(kv.key == "lifecycle state" and kv.value == "unconfigured" for kv in d.status[0].values)
            for d in harness.diagnostics), 5.0)  # /diagnostics reports before anything is configured

        assert manager.transition(Transition.TRANSITION_CONFIGURE)
        assert manager.state() == "inactive"
        assert predictor.service is not None  # model loaded at configure
        publish = tracker(harness)
        spin_until(harness.executor, lambda: False, 2.0, publish)  # 5 periods of tracks while inactive
        assert harness.paths == [] and harness.points == []
        assert predictor.service.ticks == 0

        assert manager.transition(Transition.TRANSITION_ACTIVATE)
        assert manager.state() == "active"
        assert spin_until(harness.executor, lambda: any(harness.predicted_ids(m) == {1, 2} for m in harness.paths), 15.0, publish)

        assert manager.transition(Transition.TRANSITION_DEACTIVATE)
        assert manager.state() == "inactive"
        spin_until(harness.executor, lambda: False, 0.3, publish)  # what was in flight arrives
        n_paths, n_points, ticks = len(harness.paths), len(harness.points), predictor.service.ticks
        spin_until(harness.executor, lambda: False, 2.0, publish)
        assert (len(harness.paths), len(harness.points), predictor.service.ticks) == (n_paths, n_points, ticks)  # output stopped
        assert spin_until(harness.executor, lambda: any(
            any(kv.key == "lifecycle state" and kv.value == "inactive" for kv in d.status[0].values) for d in harness.diagnostics[-2:]),
            3.0, publish)

        assert manager.transition(Transition.TRANSITION_ACTIVATE)  # back again: predicting resumes
        n_paths = len(harness.paths)
        assert spin_until(harness.executor, lambda: any(harness.predicted_ids(m) == {1, 2} for m in harness.paths[n_paths:]), 15.0,
                          publish)
        assert manager.transition(Transition.TRANSITION_DEACTIVATE)

        assert manager.transition(Transition.TRANSITION_CLEANUP)
        assert manager.state() == "unconfigured"
        assert predictor.service is None and predictor.outputs is None
        ns = predictor.get_namespace()
        assert {p.topic_name for p in predictor.publishers} & {f"{ns}/predicted_paths", f"{ns}/predicted_points"} == set()

        assert manager.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert manager.state() == "finalized"
    finally:
        harness.close()


def test_configure_failure_is_reported_and_recoverable(small_checkpoint: Path, tmp_path: Path) -> None:
    missing = tmp_path / "missing.pt"
    predictor = PredictorNode(parameter_overrides=[Parameter("model_path", value=str(missing)), Parameter("autostart", value=False)])
    harness = Harness(predictor)
    try:
        manager = Manager(harness)
        assert not manager.transition(Transition.TRANSITION_CONFIGURE)  # FAILURE: back to unconfigured
        assert manager.state() == "unconfigured"
        assert "does not exist" in predictor.configure_error
        assert spin_until(harness.executor, lambda: any(
            d.status[0].level == DiagnosticStatus.ERROR and "configure failed" in d.status[0].message
            and str(missing) in d.status[0].message for d in harness.diagnostics), 5.0)
        assert manager.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert manager.state() == "finalized"
    finally:
        harness.close()


def test_shutdown_from_active_frees_everything(small_checkpoint: Path) -> None:
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))  # autostart: active at once
    harness = Harness(predictor)
    try:
        manager = Manager(harness)
        assert manager.state() == "active"
        publish = tracker(harness)
        assert spin_until(harness.executor, lambda: any(harness.predicted_ids(m) == {1, 2} for m in harness.paths), 15.0, publish)
        assert manager.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert manager.state() == "finalized"
        assert predictor.service is None and predictor.timer is None and predictor.map_worker is None
        n = len(harness.paths)
        spin_until(harness.executor, lambda: False, 1.5, publish)
        assert len(harness.paths) <= n + 1  # at most one message that was already in flight
    finally:
        harness.close()


def test_autostart_failure_leaves_the_node_unconfigured(tmp_path: Path) -> None:
    """A failed autostart configure does not end the node: it stays unconfigured with the reason (reported in
    /diagnostics, test/ros/test_bringup.py). Catches a constructor that raises or destroys the node."""
    node = PredictorNode(parameter_overrides=[Parameter("model_path", value=str(tmp_path / "missing.pt"))])
    try:
        assert node.lifecycle_state == "unconfigured" and "does not exist" in node.configure_error
    finally:
        node.destroy_node()

