"""Bringup as a Nav2 robot does it, over real DDS: Nav2's lifecycle manager protocol (reproduced by a client: Nav2,
its manager and bond_core have no PyPI wheels), answers to every invalid transition, a failed autostart, the bond,
and two namespaced robots in one graph.

The client :class:`Nav2Manager` does what ``nav2_lifecycle_manager`` (Jazzy) does at ``startup()``: for every name in
``node_names``, wait for ``<node>/change_state`` and ``<node>/get_state``; ``change_state`` CONFIGURE by transition id
for each node, then ``get_state`` must be ``inactive``; then ACTIVATE for each, ``get_state`` ``active``, then (with
``bond_timeout`` > 0) a bond on topic ``bond`` with id = node name must form within the timeout. Any step that fails
or gets no answer within ``service_timeout_s`` aborts the bringup, as Nav2 does ("Failed to bring up all requested
nodes").
"""

from __future__ import annotations

from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from stgnit_ros.ros.bond import bond_available
from stgnit_ros.ros.node import PredictorNode
from test.ros.test_node import Harness, model_override, spin_until, tracker

pytestmark = pytest.mark.usefixtures("rclpy_context")


def mode0_ids(msg) -> set[int]:
    """Track ids with a first-mode model path in a ``predicted_paths`` message (``stgnit/.../mode0`` namespaces)."""
    from visualization_msgs.msg import Marker

    return {m.id for m in msg.markers if m.action == Marker.ADD and m.ns.startswith("stgnit/") and m.ns.endswith("mode0")}

#: Every transition id of lifecycle_msgs/Transition, and one that does not exist.
ALL_TRANSITIONS = list(range(0, 9)) + [42]
#: The transitions rcl's default state machine allows from each primary state (the rest must be refused).
VALID = {
    "unconfigured": {Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN},
    "inactive": {Transition.TRANSITION_CLEANUP, Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_INACTIVE_SHUTDOWN},
    "active": {Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_ACTIVE_SHUTDOWN},
    "finalized": set(),
}
EXPECTED_STATE = {Transition.TRANSITION_CONFIGURE: "inactive", Transition.TRANSITION_ACTIVATE: "active"}


class Nav2Manager:
    """``nav2_lifecycle_manager``'s startup protocol, as a client over DDS (see the module docstring)."""

    def __init__(self, node: Node, executor: SingleThreadedExecutor, node_names: list[str], bond_timeout_s: float = 0.0,
                 service_timeout_s: float = 10.0) -> None:
        self.node, self.executor = node, executor
        self.node_names = node_names
        self.bond_timeout_s = bond_timeout_s
        self.service_timeout_s = service_timeout_s
        self.clients = {n: (node.create_client(ChangeState, f"{n}/change_state"), node.create_client(GetState, f"{n}/get_state"))
                        for n in node_names}
        self.bonds: dict[str, object] = {}
        self.error = ""

    def _call(self, client, request):
        """The answer, or None if none came within the service timeout (Nav2 then fails the node)."""
        future = client.call_async(request)
        if not spin_until(self.executor, future.done, self.service_timeout_s):
            client.remove_pending_request(future)
            return None
        return future.result()

    def wait_for_services(self) -> bool:
        return spin_until(self.executor, lambda: all(c.service_is_ready() and g.service_is_ready()
                                                     for c, g in self.clients.values()), self.service_timeout_s)

    def change_state(self, name: str, transition_id: int) -> bool | None:
        """``success`` of the answer; None: no answer (the case that hung Nav2's bringup)."""
        answer = self._call(self.clients[name][0], ChangeState.Request(transition=Transition(id=transition_id)))
        return None if answer is None else bool(answer.success)

    def change_state_by_label(self, name: str, label: str) -> bool | None:
        answer = self._call(self.clients[name][0], ChangeState.Request(transition=Transition(label=label)))
        return None if answer is None else bool(answer.success)

    def get_state(self, name: str) -> str | None:
        answer = self._call(self.clients[name][1], GetState.Request())
        return None if answer is None else answer.current_state.label

    def _bond(self, name: str) -> bool:
        from bondpy.bondpy import Bond

        bond = Bond("bond", name.rsplit("/", 1)[-1], self.node)
        bond.heartbeat_timeout = self.bond_timeout_s
        bond.heartbeat_period = 0.1
        bond.start()
        self.bonds[name] = bond
        return spin_until(self.executor, lambda: bond.sm.getState().getName() != "SM.WaitingForSister", self.bond_timeout_s / 2)

    def startup(self) -> bool:
        if not self.wait_for_services():
            self.error = "services not available"
            return False
        for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
            for name in self.node_names:
                ok = self.change_state(name, transition)
                if ok is not True or self.get_state(name) != EXPECTED_STATE[transition]:
                    self.error = f"Failed to change state for node: {name} (answer {ok})"
                    return False
                if transition == Transition.TRANSITION_ACTIVATE and self.bond_timeout_s > 0 and not self._bond(name):
                    self.error = f"Server {name} was unable to be reached by bond"
                    return False
        return True

    def close(self) -> None:
        for bond in self.bonds.values():
            bond.shutdown()
        self.node.destroy_node()


def manager_for(harness: Harness, **kwargs) -> Nav2Manager:
    node = Node("stgnit_test_lifecycle_manager", namespace=harness.predictor.get_namespace())
    harness.executor.add_node(node)
    return Nav2Manager(node, harness.executor, [harness.service_prefix], **kwargs)


def managed(checkpoint: Path | None, **more) -> list[Parameter]:
    params = model_override(checkpoint) if checkpoint is not None else []
    return params + [Parameter("autostart", value=False)] + [Parameter(k, value=v) for k, v in more.items()]


def test_a_separate_nav2_manager_brings_the_node_up_by_transition_id(small_checkpoint: Path) -> None:
    """The supported bringup: its own manager (node_names = [the predictor], bond_timeout 0.0), the node with
    autostart false. CONFIGURE then ACTIVATE by id, get_state after each; the node then predicts. Catches a node
    that does not answer by id, reports a wrong state, or is not predicting once the manager says active."""
    predictor = PredictorNode(parameter_overrides=managed(small_checkpoint))
    harness = Harness(predictor)
    manager = manager_for(harness, bond_timeout_s=0.0)
    try:
        assert manager.startup(), manager.error
        assert manager.get_state(harness.service_prefix) == "active"
        publish = tracker(harness)
        assert spin_until(harness.executor, lambda: any(mode0_ids(m) == {1, 2} for m in harness.paths), 15.0, publish)
        assert predictor.service.dropped.get("executor_error", 0) == 0
    finally:
        manager.close()
        harness.close()


@pytest.mark.skipif(not bond_available(), reason="bondpy is not importable here (bond_core has no PyPI wheel; "
                    "ros-jazzy-bondpy on a ROS install): the bond with a Nav2 manager (bond_timeout 4 s) is tested there")
def test_with_bondpy_the_node_forms_nav2s_bond_at_activate(small_checkpoint: Path) -> None:
    """Nav2's default manager (bond_timeout 4 s) needs a bond from every node it activates: with bondpy the node forms
    it in on_activate (topic ``bond``, id = node name) and breaks it at deactivate."""
    predictor = PredictorNode(parameter_overrides=managed(small_checkpoint))
    harness = Harness(predictor)
    manager = manager_for(harness, bond_timeout_s=4.0)
    try:
        assert manager.startup(), manager.error
        assert predictor.manager_bond.bond is not None
        assert manager.change_state(harness.service_prefix, Transition.TRANSITION_DEACTIVATE) is True
        assert predictor.manager_bond.bond is None
    finally:
        manager.close()
        harness.close()


def test_without_bondpy_the_node_says_a_manager_needs_bond_timeout_zero(small_checkpoint: Path) -> None:
    """Where bondpy is missing the bond cannot form: the node says so in /diagnostics (``bond``), naming the manager
    setting that brings it up anyway; with bondpy the same key says the bond started. Catches a silent missing bond
    (Nav2's manager would abort the bringup after bond_timeout with no hint from this node)."""
    predictor = PredictorNode(parameter_overrides=managed(small_checkpoint))
    harness = Harness(predictor)
    manager = manager_for(harness, bond_timeout_s=0.0)
    try:
        assert manager.startup(), manager.error
        n = len(harness.diagnostics)
        assert spin_until(harness.executor, lambda: len(harness.diagnostics) > n, 3.0)
        values = {kv.key: kv.value for kv in harness.diagnostics[-1].status[0].values}
        if bond_available():
            assert values["bond"].startswith(("started", "formed", "broken"))
        else:
            assert "bondpy is not importable" in values["bond"] and "bond_timeout: 0.0" in values["bond"]
    finally:
        manager.close()
        harness.close()


def test_a_self_started_node_answers_the_managers_configure_with_failure(small_checkpoint: Path) -> None:
    """Nav2's bringup rewrites every ``autostart`` key, so a node may already be active when the manager sends
    CONFIGURE by id. rclpy raised in the service callback and answered nothing (the manager waited for ever, the error
    counted as executor_error): now the answer is success false, the node stays active and nothing is counted as an
    executor error. Nav2's manager then aborts the bringup with a message instead of hanging."""
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint))  # autostart true
    harness = Harness(predictor)
    manager = manager_for(harness, service_timeout_s=5.0)
    try:
        assert manager.wait_for_services()
        assert predictor.lifecycle_state == "active"
        assert manager.change_state(harness.service_prefix, Transition.TRANSITION_CONFIGURE) is False  # an answer
        assert not manager.startup() and "Failed to change state" in manager.error
        assert manager.get_state(harness.service_prefix) == "active"
        assert predictor.service.dropped.get("executor_error", 0) == 0
    finally:
        manager.close()
        harness.close()


def test_every_invalid_transition_is_answered_with_failure_in_every_primary_state(small_checkpoint: Path) -> None:
    """In unconfigured, inactive, active and finalized: every transition id that state does not allow (and an id that
    does not exist, and a label that does not apply) gets an answer with success false, and the state is unchanged.
    Catches any transition request left without an answer (rclpy's handler raises for an invalid id)."""
    predictor = PredictorNode(parameter_overrides=managed(small_checkpoint))
    harness = Harness(predictor)
    manager = manager_for(harness, service_timeout_s=5.0)
    name = harness.service_prefix
    try:
        assert manager.wait_for_services()
        path = [None, Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_ACTIVE_SHUTDOWN]
        for step in path:
            if step is not None:
                assert manager.change_state(name, step) is True
            state = manager.get_state(name)
            assert state in VALID
            for transition in ALL_TRANSITIONS:
                if transition in VALID[state]:
                    continue
                assert manager.change_state(name, transition) is False, (state, transition)
                assert manager.get_state(name) == state, (state, transition)
            wrong_label = "activate" if state in ("unconfigured", "active", "finalized") else "deactivate"
            assert manager.change_state_by_label(name, wrong_label) is False and manager.get_state(name) == state
        assert manager.get_state(name) == "finalized"
    finally:
        manager.close()
        harness.close()


def test_a_failed_autostart_configure_leaves_the_node_unconfigured_and_reporting(tmp_path: Path) -> None:
    """autostart with a missing model: the node does not exit; it stays unconfigured, /diagnostics says ERROR with
    the reason, and the lifecycle services keep answering (a configure again fails with the same reason, answered).
    Catches a node that raises or destroys itself (the process exited with status 1)."""
    missing = tmp_path / "missing.pt"
    predictor = PredictorNode(parameter_overrides=[Parameter("model_path", value=str(missing))])  # autostart true
    harness = Harness(predictor)
    manager = manager_for(harness, service_timeout_s=5.0)
    try:
        assert manager.wait_for_services()
        assert manager.get_state(harness.service_prefix) == "unconfigured"
        assert spin_until(harness.executor, lambda: any(
            d.status[0].level == DiagnosticStatus.ERROR and "configure failed" in d.status[0].message
            and str(missing) in d.status[0].message for d in harness.diagnostics), 5.0)
        assert manager.change_state(harness.service_prefix, Transition.TRANSITION_CONFIGURE) is False
        assert manager.get_state(harness.service_prefix) == "unconfigured"
    finally:
        manager.close()
        harness.close()


def test_two_namespaced_robots_report_under_their_own_names() -> None:
    """Two predictors in one graph, namespaces robot1 and robot2: their /diagnostics statuses carry the namespace,
    so a diagnostic aggregator keeps them apart. Catches a status name without the namespace (both were
    ``stgnit_predictor: prediction``)."""
    nodes = [PredictorNode(namespace=f"/{ns}", parameter_overrides=[Parameter("autostart", value=False)])
             for ns in ("robot1", "robot2")]
    listener = Node("stgnit_test_diagnostics_listener")
    received: list[DiagnosticArray] = []
    listener.create_subscription(DiagnosticArray, "/diagnostics", received.append, 10)
    executor = SingleThreadedExecutor()
    for node in [*nodes, listener]:
        executor.add_node(node)
    try:
        names = lambda: {s.name for d in received for s in d.status}  # noqa: E731
        expected = {"robot1/stgnit_predictor: prediction", "robot2/stgnit_predictor: prediction"}
        assert spin_until(executor, lambda: expected <= names(), 5.0), names()
        hardware = {s.hardware_id for d in received for s in d.status}
        assert {"robot1/stgnit_predictor", "robot2/stgnit_predictor"} <= hardware
    finally:
        executor.shutdown()
        listener.destroy_node()
        for node in nodes:
            node.destroy_node()
