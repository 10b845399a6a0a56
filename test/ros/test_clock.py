"""/diagnostics keeps reporting on wall time when the sim clock is missing or stops, over real DDS."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from stgnit_ros.ros.clock_monitor import ClockMonitor
from stgnit_ros.ros.messages import ns_to_stamp
from stgnit_ros.ros.node import PredictorNode
from test.ros.test_node import Harness, model_override, spin_until

pytestmark = pytest.mark.usefixtures("rclpy_context")


def clock_value(d) -> str:
    return next((kv.value for kv in d.status[0].values if kv.key == "clock"), "")


@pytest.mark.slow  # seconds of waiting on DDS and clocks: `make test` runs it, `make test-fast` does not
def test_no_clock_then_a_stalled_clock_are_reported(small_checkpoint: Path) -> None:
    predictor = PredictorNode(parameter_overrides=model_override(small_checkpoint) + [Parameter("use_sim_time", value=True)])
    harness = Harness(predictor)
    try:
        # no /clock at all: the ROS-clock timers never fire, the steady-clock diagnostics still do
        assert spin_until(harness.executor, lambda: any(
            d.status[0].level == DiagnosticStatus.WARN and "no clock" in d.status[0].message for d in harness.diagnostics), 5.0)
        assert predictor.service.ticks == 0

        sim = [100_000_000_000]
        paced = [0.0]

        def advance() -> None:  # a 10 Hz /clock, 0.1 s of sim time per message
            if time.monotonic() - paced[0] >= 0.1:
                paced[0] = time.monotonic()
                sim[0] += 100_000_000
                harness.clock_pub.publish(Clock(clock=ns_to_stamp(sim[0])))

        n = len(harness.diagnostics)
        assert spin_until(harness.executor, lambda: any(clock_value(d).startswith("OK: sim time") for d in harness.diagnostics[n:]),
                          8.0, advance)
        assert spin_until(harness.executor, lambda: predictor.service.ticks >= 2, 5.0, advance)  # ticking on sim time
        ticks = predictor.service.ticks

        n = len(harness.diagnostics)  # /clock stops (a paused or crashed bag player)
        assert spin_until(harness.executor, lambda: any(
            d.status[0].level == DiagnosticStatus.ERROR and "clock stalled" in d.status[0].message for d in harness.diagnostics[n:]), 5.0)
        assert predictor.service.ticks <= ticks + 1
        n = len(harness.diagnostics)
        assert spin_until(harness.executor, lambda: any(clock_value(d).startswith("OK") for d in harness.diagnostics[n:]), 8.0, advance)
    finally:
        harness.close()


def test_clock_monitor_states() -> None:
    monitor = ClockMonitor(period_ns=400_000_000)
    assert monitor.poll(False, 5, 0).level == 0
    assert monitor.poll(True, 0, 0).level == 1
    assert monitor.poll(True, 10_000, 1_000_000_000).level == 0
    assert monitor.poll(True, 10_000, 1_700_000_000).level == 0  # 0.7 s still: under 2 periods
    stalled = monitor.poll(True, 10_000, 1_900_000_000)
    assert stalled.level == 2 and "stalled" in stalled.text and "0.9 s" in stalled.text
    assert monitor.poll(True, 10_001, 2_000_000_000).level == 0  # moving again
