"""Lifecycle paths beyond the straight run: cleanup then configure again, shutdown from inactive, a successful configure
after a failed one, input arriving while inactive, and a map conversion in flight at deactivate or cleanup.

Transitions are triggered in-process (``trigger_*``, what the lifecycle services call); tracks and maps travel over
real DDS from the harness node."""

from __future__ import annotations

import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from visualization_msgs.msg import MarkerArray

from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.ros.messages import occupancy_grid_message
from stgnit_ros.ros.node import MAP_DISCARDED, PredictorNode
from test.ros.test_node import Harness, model_override, spin_until, tracker

pytestmark = pytest.mark.usefixtures("rclpy_context")

SUCCESS = TransitionCallbackReturn.SUCCESS


def copy_checkpoint(checkpoint: Path, to: Path) -> None:
    """``checkpoint`` and the files beside it of the same stem (its ONNX export) as ``to`` (``<stem>.pt``)."""
    for f in checkpoint.parent.glob(f"{checkpoint.stem}.*"):
        shutil.copy(f, to.parent / (to.stem + f.name[len(checkpoint.stem):]))


def unstarted(checkpoint: Path | str, **more) -> PredictorNode:
    return PredictorNode(parameter_overrides=model_override(Path(checkpoint), autostart=False, **more))


def predicts(harness: Harness, publish, timeout_s: float = 15.0) -> bool:
    n = len(harness.paths)
    return spin_until(harness.executor, lambda: any(harness.predicted_ids(m) == {1, 2} for m in harness.paths[n:]), timeout_s,
                      publish)


def publishers_on(predictor: PredictorNode, topic: str) -> int:
    return sum(1 for p in predictor.publishers if p.topic_name == f"{predictor.get_namespace()}/{topic}")


def wall_grid(stamp_ns: int, row: int = 40) -> object:
    occupied = np.zeros((100, 200), dtype=bool)
    occupied[row : row + 2, :] = True
    return occupancy_grid_message(OccupancyMap(occupied, 0.1, np.array([0.0, -6.0]), "map"), stamp_ns)


def test_cleanup_then_configure_again(small_checkpoint: Path) -> None:
    """Catches a cleanup that leaves the old service, publishers or map worker behind (configure again would then
    run beside them: two publishers per output, the old tracks and map carried over), or a configure that cannot
    run a second time: after cleanup and configure, one publisher per output, a new service holding nothing, and it
    predicts again once active."""
    harness = Harness(unstarted(small_checkpoint))
    predictor = harness.predictor
    try:
        publish = tracker(harness)
        assert predictor.trigger_configure() == SUCCESS and predictor.trigger_activate() == SUCCESS
        harness.map_pub.publish(wall_grid(harness.node.get_clock().now().nanoseconds))
        assert predicts(harness, publish)
        assert spin_until(harness.executor, lambda: predictor.service.map is not None, 10.0, publish)
        first_service, first_worker = predictor.service, predictor.map_worker
        assert len(first_service.buffers) == 2

        assert predictor.trigger_deactivate() == SUCCESS and predictor.trigger_cleanup() == SUCCESS
        assert predictor.lifecycle_state == "unconfigured"
        assert predictor.service is None and predictor.callbacks is None and predictor.map_worker is None
        assert publishers_on(predictor, "predicted_paths") == 0 and publishers_on(predictor, "predicted_points") == 0
        assert not first_worker._thread.is_alive()  # noqa: SLF001 - the old worker thread ended

        assert predictor.trigger_configure() == SUCCESS
        assert predictor.lifecycle_state == "inactive"
        assert predictor.service is not None and predictor.service is not first_service
        assert len(predictor.service.buffers) == 0 and predictor.service.map is None and predictor.service.ticks == 0
        assert publishers_on(predictor, "predicted_paths") == 1 and publishers_on(predictor, "predicted_points") == 1
        assert predictor.trigger_activate() == SUCCESS
        assert predicts(harness, publish)
        assert spin_until(harness.executor, lambda: predictor.service.map is not None, 10.0, publish)  # latched: received anew
    finally:
        harness.close()


def test_shutdown_from_inactive(small_checkpoint: Path) -> None:
    """Catches a shutdown from inactive that does not free the service, the map worker and the publishers, or does not
    finish the node (``finalized``, what ``main`` waits for)."""
    harness = Harness(unstarted(small_checkpoint))
    predictor = harness.predictor
    try:
        publish = tracker(harness)
        assert predictor.trigger_configure() == SUCCESS and predictor.trigger_activate() == SUCCESS
        assert predicts(harness, publish)
        assert predictor.trigger_deactivate() == SUCCESS
        worker = predictor.map_worker
        assert predictor.lifecycle_state == "inactive" and not predictor.finalized.done()
        assert predictor.trigger_shutdown() == SUCCESS
        assert predictor.lifecycle_state == "finalized" and predictor.finalized.done()
        assert predictor.service is None and predictor.callbacks is None and predictor.timer is None
        assert predictor.map_worker is None and not worker._thread.is_alive()  # noqa: SLF001
        assert publishers_on(predictor, "predicted_paths") == 0 and publishers_on(predictor, "predicted_points") == 0
        assert harness.tracks_reliable.get_subscription_count() == 0
    finally:
        harness.close()


@pytest.mark.slow  # seconds of waiting on DDS and clocks: `make test` runs it, `make test-fast` does not
@pytest.mark.parametrize("failure", ["missing_model", "num_modes_over_the_model"])
def test_a_successful_configure_after_a_failed_one(small_checkpoint: Path, tmp_path: Path, failure: str) -> None:
    """Catches a failed configure that leaves something behind which makes the next attempt fail or report stale
    trouble: once the cause is fixed (the model file appears; ``num_modes`` set within the model's modes while
    unconfigured), configure succeeds, the error is gone from the node and from ``/diagnostics``, and it predicts."""
    model = tmp_path / "model.pt"
    if failure == "missing_model":
        predictor = unstarted(model)
    else:
        copy_checkpoint(small_checkpoint, model)
        predictor = unstarted(model, num_modes=5)  # within the declared range, more than the model's 3
    harness = Harness(predictor)
    try:
        assert predictor.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert predictor.lifecycle_state == "unconfigured" and predictor.service is None
        reason = "does not exist" if failure == "missing_model" else "num_modes"
        assert reason in predictor.configure_error
        assert spin_until(harness.executor, lambda: any(d.status[0].level == DiagnosticStatus.ERROR and "configure failed" in
                                                        d.status[0].message for d in harness.diagnostics), 5.0)
        if failure == "missing_model":
            copy_checkpoint(small_checkpoint, model)
        else:
            result = predictor.set_parameters([Parameter("num_modes", value=3)])[0]
            assert result.successful, result.reason
        assert predictor.trigger_configure() == SUCCESS
        assert predictor.configure_error is None and predictor.service is not None
        assert predictor.service.config.num_modes == 3
        n = len(harness.diagnostics)
        assert spin_until(harness.executor, lambda: len(harness.diagnostics) > n + 1, 5.0)
        assert all("configure failed" not in d.status[0].message for d in harness.diagnostics[n + 1:])
        assert predictor.trigger_activate() == SUCCESS
        assert predicts(harness, tracker(harness))
    finally:
        harness.close()


@pytest.mark.slow  # seconds of waiting on DDS and clocks: `make test` runs it, `make test-fast` does not
def test_tracks_arriving_while_inactive_are_not_predicted(small_checkpoint: Path) -> None:
    """Catches a node that takes in or predicts tracks while inactive (subscribed or ticking before activate, or
    after deactivate) and only withholds the output: a listener beside it receives the tracker's messages all the while
    (so input was there), the node stores none of them, ticks never and publishes nothing; after activate it does."""
    harness = Harness(unstarted(small_checkpoint))
    predictor = harness.predictor
    heard: list[MarkerArray] = []
    harness.node.create_subscription(MarkerArray, "tracks", heard.append, 10)
    try:
        publish = tracker(harness)
        assert predictor.trigger_configure() == SUCCESS
        service = predictor.service
        assert spin_until(harness.executor, lambda: len(heard) >= 15, 10.0, publish)  # 1.5 s of tracks, inactive
        assert harness.tracks_reliable.get_subscription_count() == 1  # the listener only
        assert service.observations_stored == 0 and len(service.buffers) == 0 and service.ticks == 0
        assert harness.paths == [] and harness.points == []

        assert predictor.trigger_activate() == SUCCESS
        assert predicts(harness, publish)
        assert service.observations_stored > 0

        assert predictor.trigger_deactivate() == SUCCESS
        spin_until(harness.executor, lambda: False, 0.3, publish)  # what was in flight arrives
        stored, ticks, n_paths, n_heard = service.observations_stored, service.ticks, len(harness.paths), len(heard)
        assert spin_until(harness.executor, lambda: len(heard) >= n_heard + 15, 10.0, publish)
        assert (service.observations_stored, service.ticks, len(harness.paths)) == (stored, ticks, n_paths)
    finally:
        harness.close()


class GatedPrepare:
    """Wraps the node's ``prepare_map`` so that a conversion waits for ``gate``: holds one in flight."""

    def __init__(self, callbacks) -> None:
        self.original = callbacks.prepare_map
        self.gate, self.started = threading.Event(), threading.Event()
        self.done = threading.Event()
        callbacks.prepare_map = self

    def __call__(self, msg, receive_ns):
        self.thread = threading.get_ident()
        self.started.set()
        self.gate.wait(10.0)
        try:
            return self.original(msg, receive_ns)
        finally:
            self.done.set()


def test_a_map_converting_at_deactivate_is_not_installed(small_checkpoint: Path) -> None:
    """Catches a conversion on the executor's thread (the timer could not tick while it is held) and a deactivate that
    lets the conversion in flight install its map afterwards (the worker's ``cancel`` not called, or not honoured):
    the node stays without a map while inactive, counts the dropped conversion, and receives the latched map anew
    when activated again; and a discarded map missing from ``/diagnostics``."""
    harness = Harness(PredictorNode(parameter_overrides=model_override(small_checkpoint)))
    predictor = harness.predictor
    try:
        gated = GatedPrepare(predictor.callbacks)
        assert spin_until(harness.executor, lambda: harness.map_pub.get_subscription_count() == 1, 10.0)
        harness.map_pub.publish(wall_grid(harness.node.get_clock().now().nanoseconds))
        assert spin_until(harness.executor, gated.started.is_set, 10.0)
        # off the timer's thread: the conversion runs elsewhere and the node ticks on while it cannot finish
        assert gated.thread != threading.get_ident()
        ticks = predictor.service.ticks
        assert spin_until(harness.executor, lambda: predictor.service.ticks >= ticks + 2, 5.0) and not gated.done.is_set()
        assert predictor.trigger_deactivate() == SUCCESS
        worker = predictor.map_worker
        gated.gate.set()
        assert gated.done.wait(10.0) and spin_until(harness.executor, worker.idle, 5.0)
        assert predictor.service.map is None and worker.discarded == 1 and worker.converted == 0
        # the dropped conversion is shown in /diagnostics beside the other map counters, not only counted
        values = {kv.key: kv.value for kv in predictor.diagnostics().status[0].values}
        assert values[f"skipped: {MAP_DISCARDED}"] == "1", values
        assert predictor.trigger_activate() == SUCCESS
        assert spin_until(harness.executor, lambda: predictor.service.map is not None, 10.0)
        assert worker.converted == 1
    finally:
        harness.close()


def test_a_map_converting_at_cleanup_is_not_installed_after_configure(small_checkpoint: Path) -> None:
    """Catches a conversion started before cleanup that lands in the next configuration (the old worker's result
    installed into the new service): still in flight through deactivate, cleanup and configure, its map appears
    neither in the old service nor in the new one."""
    harness = Harness(PredictorNode(parameter_overrides=model_override(small_checkpoint)))
    predictor = harness.predictor
    try:
        old_service = predictor.service
        gated = GatedPrepare(predictor.callbacks)
        assert spin_until(harness.executor, lambda: harness.map_pub.get_subscription_count() == 1, 10.0)
        harness.map_pub.publish(wall_grid(harness.node.get_clock().now().nanoseconds))
        assert spin_until(harness.executor, gated.started.is_set, 10.0)
        opener = threading.Timer(0.5, gated.gate.set)  # opens while cleanup waits for the old worker thread
        opener.start()
        try:
            assert predictor.trigger_deactivate() == SUCCESS and predictor.trigger_cleanup() == SUCCESS
            assert predictor.trigger_configure() == SUCCESS
        finally:
            opener.join()
        assert gated.done.wait(10.0)
        spin_until(harness.executor, lambda: False, 0.3)
        assert old_service.map is None and predictor.service.map is None
    finally:
        harness.close()
