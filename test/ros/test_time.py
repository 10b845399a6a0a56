"""Time: sim time jumping backwards and forwards, bursts inside one step, a 30 s silence.

Each case gives sensible output and one clear warning. The node's own
callbacks are driven in simulated time (as the bag replay does), a 10 Hz
tracker publishing real MarkerArrays.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from stgnit_ros.core.service import PredictionService, ServiceConfig, TickResult
from stgnit_ros.ros.callbacks import PredictorCallbacks
from stgnit_ros.ros.messages import track_markers_message

START = 2_000_000_000_000  # ns
PERIOD = 400_000_000
TRACKER_DT = 100_000_000  # 10 Hz
IDS = np.arange(4)


class Log:
    def __init__(self) -> None:
        self.records: list[tuple[int, str]] = []

    def __call__(self, level: int, text: str) -> None:
        self.records.append((level, text))

    def warnings(self) -> list[str]:
        return [t for lvl, t in self.records if lvl >= logging.WARNING]


def positions(t_ns: int) -> np.ndarray:
    t = (t_ns - START) / 1e9
    return np.stack([1.0 * t + 3.0 * IDS, 0.2 * t - IDS], axis=1)


class SimNode:
    """The node's callbacks, a 2.5 Hz timer and a 10 Hz tracker in simulated time."""

    def __init__(self, checkpoint: Path) -> None:
        self.log = Log()
        self.cb = PredictorCallbacks(PredictionService.from_config(ServiceConfig(model_path=str(checkpoint)), log=self.log))
        self.clock = START
        self.next_tick = START + 100_000_000
        self.results: list[TickResult] = []

    def run(self, seconds: float, tracker: bool = True) -> None:
        """Advance the clock by ``seconds``: tracker messages every 0.1 s, ticks every 0.4 s."""
        end = self.clock + round(seconds * 1e9)
        while self.clock + TRACKER_DT <= end:
            self.clock += TRACKER_DT
            while self.next_tick <= self.clock:
                self.tick(self.next_tick)
            if tracker:
                self.publish(self.clock, self.clock)

    def publish(self, stamp_ns: int, receive_ns: int) -> None:
        self.cb.on_tracks(track_markers_message(IDS, positions(stamp_ns), "map", stamp_ns), receive_ns)

    def tick(self, tick_ns: int) -> TickResult:
        out = self.cb.on_tick(tick_ns)
        assert out is not None, dict(self.cb.service.dropped)
        self.results.append(out[0])
        self.next_tick = tick_ns + PERIOD
        return out[0]

    def jump(self, seconds: float) -> None:
        """The clock jumps (a bag looping or skipping): the timer and the tracker continue from there."""
        self.clock += round(seconds * 1e9)
        self.next_tick = self.clock + 100_000_000

    def predicted(self) -> int:
        return len(self.results[-1].ids)


def test_clock_jumping_back(tiny_checkpoint: Path) -> None:
    node = SimNode(tiny_checkpoint)
    node.run(4.0)
    assert node.predicted() == 4 and not node.log.warnings()
    node.jump(-60.0)
    node.run(0.4)
    assert node.predicted() == 0  # histories cleared: nothing from the other timeline
    node.run(2.0)
    assert node.predicted() == 4  # predicting again after 3 steps
    (warning,) = node.log.warnings()
    assert "clock jumped back by 59.6" in warning  # measured from the last tick
    assert np.isfinite(node.results[-1].paths).all()


def test_clock_jumping_forward(tiny_checkpoint: Path) -> None:
    node = SimNode(tiny_checkpoint)
    node.run(4.0)
    node.jump(30.0)
    node.tick(node.next_tick)  # the first tick after the jump, before any new detection
    assert node.predicted() == 0 and len(node.cb.service.buffers) == 0  # 30 s old tracks are forgotten
    node.run(2.0)
    assert node.predicted() == 4
    (warning,) = node.log.warnings()
    assert "no tick for 30" in warning and "clock jumped forward" in warning
    # Tracks first, then the tick: still one warning, and the old detections play no part.
    node = SimNode(tiny_checkpoint)
    node.run(4.0)
    node.jump(30.0)
    node.publish(node.clock, node.clock)
    first = node.tick(node.next_tick)
    assert np.isnan(first.history[:-1]).all()  # only the new detection is in the window
    node.run(2.0)
    assert node.predicted() == 4 and len(node.log.warnings()) == 1


def test_bursts_inside_one_step(tiny_checkpoint: Path) -> None:
    node = SimNode(tiny_checkpoint)
    node.run(3.2)
    node.tick(node.next_tick)
    step_end = node.next_tick - 100_000_000  # the step the next tick predicts from ends here
    stamps = step_end - 390_000_000 + np.arange(10) * 30_000_000  # 10 messages inside (step_end - 0.4 s, step_end]
    for s in stamps:  # in order: all kept; the step's end position is extrapolated from the latest two
        node.publish(int(s), int(s) + 5_000_000)
    result = node.tick(node.next_tick)
    np.testing.assert_allclose(result.history[-1], positions(step_end))  # history_sampling interpolate (the default)
    assert not node.log.warnings() and node.predicted() == 4
    # The next step's burst delivered at once and in reverse: the first (latest) is kept, the other 9 are late.
    step_end = node.next_tick - 100_000_000
    stamps = step_end - 390_000_000 + np.arange(10) * 30_000_000
    for s in stamps[::-1]:
        node.publish(int(s), int(stamps[-1]) + 5_000_000)
    result = node.tick(node.next_tick)
    np.testing.assert_allclose(result.history[-1], positions(step_end))  # from the kept one and the step before's
    assert node.cb.service.dropped["stamp_out_of_order"] == 9 * len(IDS)
    (warning,) = node.log.warnings()  # one warning for the 36 late detections
    assert "stamp_out_of_order" in warning
    assert node.predicted() == 4
    node.clock = int(stamps[-1]) + 5_000_000
    node.run(2.0)
    assert node.predicted() == 4 and len(node.log.warnings()) == 1


def test_a_30_s_silence(tiny_checkpoint: Path) -> None:
    node = SimNode(tiny_checkpoint)
    node.run(4.0)
    node.run(30.0, tracker=False)
    assert node.predicted() == 0 and len(node.cb.service.buffers) == 0
    assert node.cb.service.skipped["stale_track"] == len(IDS)
    (warning,) = node.log.warnings()
    assert "no tracks message for 3." in warning
    node.run(2.0)
    assert node.predicted() == 4
    assert len(node.log.warnings()) == 1
    assert any("tracks again after 30" in t for lvl, t in node.log.records if lvl == logging.INFO)
    # The ticks went on at the timer's rate through the silence.
    stamps = np.array([r.stamp_ns for r in node.results])
    assert (np.diff(stamps) == PERIOD).all()
