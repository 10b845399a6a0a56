"""Import layering: the bag replay drives the node's callbacks without the lifecycle node."""

from __future__ import annotations

import subprocess
import sys


def test_replay_does_not_import_the_lifecycle_node() -> None:
    """Catches ``bags/replay.py``, its CLI ``tools/replay.py`` (or ``ros/callbacks.py``) importing ``ros/node.py``
    again: the replay would then pull in rclpy's lifecycle node and its executor machinery, which it must not need."""
    code = ("import sys, stgnit_ros.tools.replay, stgnit_ros.bags.replay, stgnit_ros.ros.callbacks; "
            "print(sorted(m for m in sys.modules if m in ('stgnit_ros.ros.node', 'rclpy.lifecycle')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
