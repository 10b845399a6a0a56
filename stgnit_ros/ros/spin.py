"""Spinning the predictor until it is done, and closing it: what ``main`` runs around the lifecycle node."""

from __future__ import annotations

import time
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException

#: Seconds the process keeps spinning after the lifecycle shutdown transition, so that DDS
#: delivers the transition's answer to the manager before the node leaves the graph (under
#: load, tearing down at once lost it: the manager waited in vain).
SHUTDOWN_LINGER_S = 1.0


def linger(node: Any, seconds: float) -> None:
    """Keep spinning ``seconds`` after the lifecycle shutdown (only a grace period: it ends early, quietly, when the
    context goes down or the executor raises)."""
    end = time.monotonic() + seconds
    while rclpy.ok() and time.monotonic() < end:
        try:
            rclpy.spin_once(node, timeout_sec=0.05)
        except Exception:  # noqa: BLE001 - the node is finished; nothing is lost by leaving now
            return


def spin_until_finalized(node: Any) -> None:
    """Spin ``node`` until its lifecycle shutdown (``node.finalized``) or until the context is shut down (SIGINT).

    The node's own callbacks guard themselves; an error rclpy raises out of the executor beside them
    (e.g. taking a message fails) does not end the node: while the context runs it is counted
    (``node.count_executor_error``: ``executor_error``, in ``/diagnostics``) and logged, throttled, and spinning
    goes on. Once SIGINT has shut the context down, such an error (a take racing the shutdown) ends the spin quietly.
    """
    while rclpy.ok() and not node.finalized.done():
        try:
            rclpy.spin_until_future_complete(node, node.finalized)
        except ExternalShutdownException:  # an Exception too: the shutdown itself, for main (KeyboardInterrupt is not caught here)
            raise
        except Exception as exc:  # noqa: BLE001 - the node must keep running
            if not rclpy.ok():
                return
            node.count_executor_error(exc)


def close(node: Any | None) -> None:
    """Destroy ``node`` (if any) and shut the context down."""
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()
