"""The launch file's tf remaps, as Nav2's bringup makes them: ``/tf`` -> ``tf`` and ``/tf_static`` -> ``tf_static``.

``launch_ros`` has no PyPI wheel, so where it is missing the remaps are read from the launch file's source and applied
to a real rclpy node in a namespace, which must then resolve tf2's absolute subscriptions into that namespace. Where
``launch_ros`` imports, the generated launch description is checked too.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest
from std_msgs.msg import String

REPO = Path(__file__).resolve().parents[2]
LAUNCH = REPO / "launch" / "predictor.launch.py"

pytestmark = pytest.mark.usefixtures("rclpy_context")


def tf_remaps_from_source() -> list[tuple[str, str]]:
    """``TF_REMAPS`` of the launch file, and a check that the predictor's ``Node(...)`` remappings include it."""
    tree = ast.parse(LAUNCH.read_text())
    (value,) = [n.value for n in tree.body if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "TF_REMAPS"]
    remaps = [tuple(pair) for pair in ast.literal_eval(value)]
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "Node"]
    (predictor,) = [c for c in calls if any(k.arg == "executable" and getattr(k.value, "value", "") == "predictor"
                                           for k in c.keywords)]
    (remappings,) = [k.value for k in predictor.keywords if k.arg == "remappings"]
    starred = {e.value.id for e in remappings.elts if isinstance(e, ast.Starred) and isinstance(e.value, ast.Name)}
    assert "TF_REMAPS" in starred, "the predictor node does not get TF_REMAPS"
    return remaps


def test_the_launch_file_remaps_tf_like_nav2_bringup() -> None:
    """Catches a launch file without the remaps (every detection outside global_frame then dropped on a namespaced
    robot: tf2 listened to the root /tf while the robot's transforms are on /robot1/tf)."""
    assert tf_remaps_from_source() == [("/tf", "tf"), ("/tf_static", "tf_static")]


@pytest.mark.parametrize(("namespace", "expected"), [("/robot1", "/robot1"), ("/", "")])
def test_the_remaps_put_tf2s_subscriptions_in_the_robots_namespace(namespace: str, expected: str) -> None:
    """The remaps as written, given to rclpy as ``-r`` rules: a subscription to the absolute ``/tf`` and ``/tf_static``
    (what tf2_ros' TransformListener creates) resolves to ``<namespace>/tf``; without a namespace it stays ``/tf``.
    Catches a remap of the wrong direction or of a relative name (which would not touch tf2's absolute topics)."""
    from rclpy.node import Node

    args = ["--ros-args", "-r", f"__ns:={namespace}"]
    for source, target in tf_remaps_from_source():
        args += ["-r", f"{source}:={target}"]
    node = Node("stgnit_test_tf_remap", cli_args=args)
    try:
        tf = node.create_subscription(String, "/tf", lambda _: None, 10)
        static = node.create_subscription(String, "/tf_static", lambda _: None, 10)
        assert (tf.topic_name, static.topic_name) == (f"{expected}/tf", f"{expected}/tf_static")
    finally:
        node.destroy_node()


def test_the_generated_launch_description_carries_the_remaps() -> None:
    if importlib.util.find_spec("launch_ros") is None:
        pytest.skip("launch_ros is not installed here (no PyPI wheel): the remaps are checked from the source above")
    from launch_ros.actions import Node as LaunchNode

    spec = importlib.util.spec_from_file_location("predictor_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    (predictor,) = [e for e in module.generate_launch_description().entities
                    if isinstance(e, LaunchNode) and e.node_executable == "predictor"]
    remaps = [(a, b) for a, b in predictor._Node__remappings if isinstance(a, str) and isinstance(b, str)]  # noqa: SLF001
    assert ("/tf", "tf") in remaps and ("/tf_static", "tf_static") in remaps
