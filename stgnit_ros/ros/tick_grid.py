"""The due time of each tick on the tick timer's exact grid."""

from __future__ import annotations


class TickGrid:
    """Snaps each tick to the grid of the first one: a late tick keeps its due time, skipped ones are gaps."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = int(period_ns)
        self._origin_ns: int | None = None

    def reset(self) -> None:
        """Start a new grid at the next tick (the timer was created anew)."""
        self._origin_ns = None

    def due_ns(self, now_ns: int, until_next_ns: int | None) -> int:
        """The time the tick running at ``now_ns`` was due (``until_next_ns``: the timer's time until its next call).

        Estimated as the next call time minus one period (two clock reads, so off by microseconds), then snapped to
        the grid of the first tick; a clock jump (sim time looping) starts a new grid.
        """
        period = self.period_ns
        until = until_next_ns
        estimate = now_ns if until is None or not (0 <= until <= period) else now_ns + until - period
        origin = self._origin_ns
        if origin is not None:
            snapped = origin + round((estimate - origin) / period) * period
            if abs(snapped - estimate) <= period // 8:
                return snapped
        self._origin_ns = estimate
        return estimate
