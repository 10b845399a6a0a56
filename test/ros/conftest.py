"""Every in-process predictor gets its own namespace, and a node left in the graph by an earlier test fails loudly.

All tests of a run share one ROS domain (``ROS_DOMAIN_ID`` from ``test/conftest.py``). With one node name for all of
them, a predictor that an earlier test failed to destroy answers the next test's lifecycle and parameter services and
mixes its output into the next test's topics. So, for each test:

- :func:`isolated_predictor_namespace` makes ``PredictorNode(...)`` default to a namespace of that test alone
  (``/t<n>_<test name>``; an explicit ``namespace=`` or ``-r __ns:=...`` still wins). Topic names are relative, so a
  feeder node created in ``predictor.get_namespace()`` (as :class:`test.ros.test_node.Harness` does) meets it;
  services are ``predictor.get_fully_qualified_name() + "/set_parameters"`` and so on.
- Before the test starts, the graph is checked for nodes of this package's tests (``stgnit_*``) still present: one
  fails the test at set-up, naming the stale node, instead of a later assertion failing for no visible reason.
"""

from __future__ import annotations

import itertools
import re

import pytest

from stgnit_ros.ros.node import PredictorNode

_count = itertools.count(1)
#: Nodes this package's tests create are all named ``stgnit_...`` (the predictor, harnesses, feeders).
TEST_NODE_PREFIX = "stgnit_"
PROBE_NAME = "graph_probe_of_the_test_fixture"


def namespace_for(test_name: str) -> str:
    """A valid, unique ROS namespace for ``test_name``: ``/t<n>_<name>`` (alphanumerics, single underscores)."""
    token = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9]", "_", test_name)).strip("_")[:60].rstrip("_")
    return f"/t{next(_count)}_{token}"


def stale_nodes() -> list[str]:
    """Fully qualified names of ``stgnit_*`` nodes in this process's graph (empty when rclpy is not initialised)."""
    import rclpy

    if not rclpy.ok():
        return []
    probe = rclpy.create_node(PROBE_NAME, namespace="/graph_probe")
    try:
        names = probe.get_node_names_and_namespaces()
    finally:
        probe.destroy_node()
    return sorted(f"{ns.rstrip('/')}/{name}" for name, ns in names if name.startswith(TEST_NODE_PREFIX))


@pytest.fixture(autouse=True)
def isolated_predictor_namespace(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """This test's namespace, the default of every ``PredictorNode`` it creates; fails if a stale node is in the graph."""
    if "rclpy_context" in request.fixturenames:
        request.getfixturevalue("rclpy_context")  # initialised first, so that the graph can be read
        stale = stale_nodes()
        if stale:
            pytest.fail(f"stale nodes in the graph before {request.node.nodeid}: {', '.join(stale)} (an earlier test "
                        "did not destroy them; they would answer this test's services and topics)", pytrace=False)
    namespace = namespace_for(request.node.name)
    original = PredictorNode.__init__

    def init(self: PredictorNode, *args, **kwargs) -> None:
        kwargs.setdefault("namespace", namespace)
        original(self, *args, **kwargs)

    monkeypatch.setattr(PredictorNode, "__init__", init)
    return namespace
