"""The predictor as a process and in a shared graph: a double SIGINT exits cleanly,
a second node with the same name is warned about."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from stgnit_ros.ros.node import PredictorNode
from test.ros.test_node import REPO, spin_until


class Output:
    """The merged stdout/stderr of a process, read on a thread."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            self.lines.append(line)

    def wait_for(self, text: str, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if any(text in line for line in self.lines):
                return True
            time.sleep(0.05)
        return False

    def text(self) -> str:
        self._thread.join(5.0)
        return "".join(self.lines)


@pytest.mark.parametrize("gap_s", [0.01, 0.05, 0.15])
def test_double_sigint_exits_cleanly(small_checkpoint: Path, gap_s: float) -> None:
    command = [sys.executable, "-m", "stgnit_ros.ros.node", "--ros-args", "-p", f"model_path:={small_checkpoint}"]
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = Output(proc)
    try:
        assert out.wait_for("active:", 60.0), out.text()[-3000:]
        time.sleep(1.0)  # ticking
        proc.send_signal(signal.SIGINT)
        time.sleep(gap_s)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = out.text()
    assert proc.returncode == 0, text[-3000:]
    assert "Traceback" not in text, text[-3000:]


@pytest.mark.usefixtures("rclpy_context")
def test_a_second_node_with_the_same_name_is_warned_about() -> None:
    no_start = [Parameter("autostart", value=False)]  # the check runs in every lifecycle state; no model needed
    first = PredictorNode(parameter_overrides=no_start)
    listener = Node("stgnit_dup_listener")
    diagnostics = []
    listener.create_subscription(type(first.diagnostics()), "/diagnostics", diagnostics.append, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(first)
    executor.add_node(listener)
    second = None
    try:
        spin_until(executor, lambda: False, 2.5)
        assert first.duplicate_name == ""  # alone: no warning
        second = PredictorNode(parameter_overrides=no_start)
        executor.add_node(second)
        assert spin_until(executor, lambda: second.duplicate_name != "", 5.0)
        warned = f"2 nodes named {first.get_fully_qualified_name()}"  # this test's namespace (test/ros/conftest.py)
        assert warned in second.duplicate_name
        assert spin_until(executor, lambda: any(
            d.status[0].level == DiagnosticStatus.WARN and warned in d.status[0].message for d in diagnostics), 3.0)
    finally:
        executor.shutdown()
        listener.destroy_node()
        first.destroy_node()
        if second is not None:
            second.destroy_node()
