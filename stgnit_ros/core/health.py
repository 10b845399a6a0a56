"""What the service counts and reports: :class:`Counters` (dropped / skipped input, throttled warnings), :class:`Health`
and its assembly from the service's state (:func:`assemble_health`).

Every observation or message that is not used is counted by reason:
``dropped`` for bad input (warned about at most once per ``WARN_THROTTLE_S``
per reason), ``skipped`` for input that is legitimately ignored (label
markers, stale tracks; counted only).
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from stgnit_ros.core.service import TickResult
    from stgnit_ros.core.service_config import ServiceConfig

#: A bad-input warning of one reason is logged at most this often (seconds of the service clock).
WARN_THROTTLE_S = 10.0
#: Latency samples kept for the p50/p99 figures.
LATENCY_WINDOW = 200

#: Reasons whose growth since the last health report is named in ``Health.problems`` with an explanation.
EXPLAINED = {
    "frame_not_global": "tracks in a frame other than global_frame and no transform source (tf2): not used",
    "no_transform": "tracks in a frame with no transform to global_frame at their stamp: not used",
    "refused_new_track": "max_tracks is full of established tracks: new tracks are refused",
    "over_max_predicted": "more tracks than max_predicted_tracks: the rest get fallback paths",
    "impossible_jump": "detections implying a move faster than max_speed_mps: rejected",
}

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


def assemble_health(config: ServiceConfig, counters: Counters, reported_dropped: dict[str, int], last: TickResult | None,
                    latencies_s: Iterable[float], lags_ms: Iterable[float], map_state: str, map_problem: str,
                    tracks_held: int, deadline_misses: int, ticks: int, missed_ticks: int, ranked: bool,
                    guess_first: bool) -> Health:
    """The :class:`Health` of the service now; ``problems`` explains what went wrong since the report whose drop counts
    were ``reported_dropped`` (a lag beyond ``max_latency_s``, growth of the :data:`EXPLAINED` reasons, the map's problem).

    ``last``: the last tick's result (None before the first); ``latencies_s``: recent tick latencies (s); ``lags_ms``:
    recent tracker lags (ms); ``map_state``, ``map_problem``: from ``core/maps.py``.
    """
    lat = np.asarray(list(latencies_s)) * 1e3
    lags = np.asarray(list(lags_ms))
    dropped = counters.dropped
    n_pred = len(last.ids) if last else 0
    n_fb = len(last.fallback_ids) if last else 0
    problems = []
    lag_p50 = float(np.median(lags)) if len(lags) else math.nan
    if len(lags) and lag_p50 > config.max_latency_s * 1e3:
        problems.append(f"tracker stamps lag the clock by {lag_p50 / 1e3:.2f} s, more than max_latency_s = "
                        f"{config.max_latency_s} s: their detections are dropped (stamp_too_late)")
    grown = {k: v - reported_dropped.get(k, 0) for k, v in dropped.items()}
    problems += [f"{EXPLAINED[k]} ({n} since the last report)" for k, n in grown.items() if k in EXPLAINED and n > 0]
    if map_problem:
        problems.append(map_problem)
    return Health(
        tracks_held=tracks_held,
        tracks_predicted=n_pred,
        tracks_waiting=(len(last.scene_ids) - n_pred) if last else 0,
        obstacle_nodes=len(last.obstacles) if last else 0,
        latency_p50_ms=float(np.percentile(lat, 50)) if len(lat) else math.nan,
        latency_p99_ms=float(np.percentile(lat, 99)) if len(lat) else math.nan,
        deadline_misses=deadline_misses,
        ticks=ticks,
        map_state=map_state,
        dropped=dict(sorted(dropped.items())),
        skipped=dict(sorted(counters.skipped.items())),
        tracks_fallback=n_fb,
        input_lag_ms=lag_p50,
        missed_ticks=missed_ticks,
        scene_groups=last.scene_groups if last else 0,
        global_frame=config.global_frame,
        ranked=ranked,
        guess_first=guess_first,
        problems=problems,
    )
