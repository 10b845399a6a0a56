"""``spin_until_finalized``: an error rclpy raises out of the executor (outside the node's guarded callbacks, as a
failed take does) is counted and the node goes on; after the context is shut down (SIGINT) it ends the spin quietly."""

from __future__ import annotations

from pathlib import Path

import rclpy

from stgnit_ros.ros.node import PredictorNode
from stgnit_ros.ros.spin import spin_until_finalized
from test.ros.test_node import model_override


def test_an_executor_error_is_counted_and_the_node_goes_on(small_checkpoint: Path) -> None:
    rclpy.init()
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    try:
        seen: dict = {}
        calls = []

        def flaky() -> None:  # not guarded like the node's callbacks: the executor re-raises what it raises
            calls.append(1)
            if len(calls) == 1:
                raise RuntimeError("Unable to convert call argument '0' to Python object")
            if "count" not in seen:
                seen["count"] = predictor.service.counters.dropped["executor_error"]
                seen["diagnostics"] = [f"{kv.key}={kv.value}" for kv in predictor.diagnostics().status[0].values]
                seen["state"] = predictor.lifecycle_state
                predictor.trigger_shutdown()  # ends the spin through the lifecycle, as a manager would

        predictor.create_timer(0.05, flaky)
        spin_until_finalized(predictor)  # returns (the lifecycle shutdown), does not raise
        assert predictor.finalized.done()
        assert seen["count"] == 1
        assert seen["state"] == "active"
        assert any("executor_error" in text for text in seen["diagnostics"]), seen["diagnostics"]
    finally:
        predictor.destroy_node()  # else it stays in the graph and answers for /stgnit_predictor in later tests
        rclpy.try_shutdown()


def test_an_error_after_the_context_shut_down_ends_the_spin_quietly(small_checkpoint: Path) -> None:
    rclpy.init()
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))
    try:
        service = predictor.service

        def shut_down_then_fail() -> None:  # SIGINT shuts the context down; a take in flight then fails
            rclpy.shutdown()
            raise RuntimeError("take after shutdown")

        predictor.create_timer(0.05, shut_down_then_fail)
        spin_until_finalized(predictor)
        assert not rclpy.ok()
        assert not predictor.finalized.done()
        assert service.counters.dropped["executor_error"] == 0
    finally:
        predictor.destroy_node()
        rclpy.try_shutdown()
