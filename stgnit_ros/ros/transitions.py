"""Lifecycle transitions answered in every case: rclpy answers nothing to a transition that is invalid in the current
state (it raises in the ``~/change_state`` service callback), so a lifecycle manager would wait forever. The guard
answers it, with ``success: false`` and the reason logged.

This module holds the node's only use of rclpy's private lifecycle attributes (``_service_change_state``,
``_state_machine``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

#: ``lifecycle_msgs/Transition`` id of *configure*.
CONFIGURE = 1


def trigger_transition(node: LifecycleNode, transition_id: int) -> TransitionCallbackReturn:
    """Run the transition ``transition_id`` (a ``lifecycle_msgs/Transition`` id) as the change_state service does."""
    triggers = {1: node.trigger_configure, 2: node.trigger_cleanup, 3: node.trigger_activate,
                4: node.trigger_deactivate, 5: node.trigger_shutdown, 6: node.trigger_shutdown, 7: node.trigger_shutdown}
    return triggers[transition_id]()


def answer_change_state(node: LifecycleNode, request: Any, response: Any, autostart: bool) -> Any:
    """``~/change_state``: rclpy's handler, but an invalid transition gets ``success: false`` instead of no answer
    (``autostart``: the node starts itself, named in the warning about a refused *configure*)."""
    transition = request.transition
    valid = {t[0]: t[1] for t in node._state_machine.available_transitions}
    tid = transition.id
    if transition.label:
        tid = next((i for i, label in valid.items() if label == transition.label), None)
    if tid not in valid:
        state = node._state_machine.current_state[1]
        node.get_logger().warning(
            f"transition {transition.label or transition.id} refused: not valid in state '{state}' "
            f"(valid: {', '.join(sorted(valid.values())) or 'none'})"
            + ("; this node starts itself (autostart true): a lifecycle manager that manages it needs autostart "
               "false" if autostart and tid == CONFIGURE else ""))
        response.success = False
        return response
    try:
        response.success = trigger_transition(node, tid) == TransitionCallbackReturn.SUCCESS
    except Exception as exc:  # noqa: BLE001 - answer the manager whatever rclpy raised
        node.get_logger().error(f"transition {tid} failed: {exc!r}")
        response.success = False
    return response


def guard_change_state(node: LifecycleNode, autostart: Callable[[], bool]) -> None:
    """Serve ``node``'s ``~/change_state`` with :func:`answer_change_state` (``autostart`` read at each request)."""
    node._service_change_state.callback = lambda request, response: answer_change_state(node, request, response,
                                                                                         autostart())
