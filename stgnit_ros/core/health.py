"""What the service counts and reports: :class:`Counters` (dropped / skipped input, throttled warnings) and :class:`Health`.

Every observation or message that is not used is counted by reason:
``dropped`` for bad input (warned about at most once per ``WARN_THROTTLE_S``
per reason), ``skipped`` for input that is legitimately ignored (label
markers, stale tracks; counted only).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

#: A bad-input warning of one reason is logged at most this often (seconds of the service clock).
WARN_THROTTLE_S = 10.0
#: Latency samples kept for the p50/p99 figures.
LATENCY_WINDOW = 200

#: ``log(level, text)`` with a ``logging`` level.
LogFn = Callable[[int, str], None]


def python_log(level: int, text: str) -> None:
    """The default :data:`LogFn`: the ``stgnit_ros.service`` Python logger."""
    logging.getLogger("stgnit_ros.service").log(level, text)


class Counters:
    """Counts of unused input by reason, with warnings throttled per reason on the service clock."""

    def __init__(self, log: LogFn) -> None:
        self.log = log
        self.dropped: Counter = Counter()
        self.skipped: Counter = Counter()
        self._warned_at: dict[str, int] = {}
        self._said_once: set[str] = set()

    def due(self, topic: str, now_ns: int) -> bool:
        """True at most once per ``WARN_THROTTLE_S`` per ``topic`` (and again after the clock went back)."""
        last = self._warned_at.get(topic)
        if last is None or now_ns - last >= WARN_THROTTLE_S * 1e9 or now_ns < last:
            self._warned_at[topic] = now_ns
            return True
        return False

    def reject(self, reason: str, count: int, detail: str, now_ns: int) -> None:
        """Count ``count`` rejected items of ``reason`` and warn (throttled per reason)."""
        if count <= 0:
            return
        self.dropped[reason] += count
        if self.due(reason, now_ns):
            self.log(logging.WARNING, f"dropped {count} ({reason}, {self.dropped[reason]} so far): {detail}")

    def skip(self, reason: str, count: int) -> None:
        """Count ``count`` legitimately ignored items of ``reason`` (no warning)."""
        if count > 0:
            self.skipped[reason] += count

    def warn(self, topic: str, text: str, now_ns: int) -> None:
        """A warning that is not a count, throttled per ``topic``."""
        if self.due(topic, now_ns):
            self.log(logging.WARNING, text)

    def say_once(self, topic: str, level: int, text: str) -> None:
        """Log ``text`` the first time ``topic`` comes up."""
        if topic not in self._said_once:
            self._said_once.add(topic)
            self.log(level, text)


@dataclass
class Health:
    """Figures for ``/diagnostics``.

    ``problems`` names what is wrong now (each a sentence); the node reports WARN
    while it is not empty. ``input_lag_ms``: median lag of the tracker messages'
    newest stamp behind the clock at receipt (recent messages). ``missed_ticks``:
    timer periods that passed with no tick (counted in ``deadline_misses`` too).
    ``ranked`` / ``guess_first``: the model scores its modes / publishes its single guess as mode 0.
    """

    tracks_held: int
    tracks_predicted: int
    tracks_waiting: int
    obstacle_nodes: int
    latency_p50_ms: float
    latency_p99_ms: float
    deadline_misses: int
    ticks: int
    map_state: str
    dropped: dict[str, int]
    skipped: dict[str, int]
    tracks_fallback: int = 0
    input_lag_ms: float = math.nan
    missed_ticks: int = 0
    scene_groups: int = 0
    global_frame: str = "map"
    ranked: bool = False
    guess_first: bool = False
    problems: list[str] = field(default_factory=list)

