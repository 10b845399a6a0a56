"""Time alignment of the tick: the time grid, late stamps, and clocks that jump or stall.

Time grid. Steps are ``STEP_S`` (0.4 s) long and end at the ticks: a tick at
time ``tau`` predicts with the 8 steps ending at ``tau - tick_delay_s`` (so
detections that arrive up to ``tick_delay_s`` late still count at t0); step
``j`` covers ``(end_j - 0.4 s, end_j]``. A track is observed at a step if a
detection stamped inside it arrived (the latest stamp wins). The buffers keep
raw stamped detections and bin them at each tick, so the grid follows the
timer exactly whatever its phase (a sim-time timer only shows its phase when
it first fires). A clock that goes backwards clears everything.

Late stamps (a camera pipeline, a tracker on another machine). Histories are
aligned to the tracks' own stamps, per tracker (marker namespace): while a
namespace sends (a message in the last step) and its newest detection lags
the nominal t0 by a step or more and at most ``max_latency_s``, its t0 is the
step that holds that detection (whole steps back, so the grid keeps the
timer's phase). The tick's t0 (``TickResult.stamp_ns``) is the latest of the
namespaces' t0s and never earlier than the previous tick's: one lagging
tracker alone moves the output back (``latency_ns``) and is predicted in full;
next to a prompt tracker it is predicted at its own t0 as a scene of its own,
and its paths are continued to the tick's t0 (:func:`align_paths`: the steps
already past dropped, each mode extended at its last velocity;
``t0_shift_steps``). A detection lagging its receipt by more than
``max_latency_s`` is dropped (``stamp_too_late``, ``core/track_store.py``).
"""

from __future__ import annotations

import logging

import numpy as np

from stgnit_ros.core.health import LogFn
from stgnit_ros.core.tracks import _EMPTY, TrackBuffers


def align_paths(paths: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """``paths [K, T_pred, S, 2]`` predicted from t0s ``shift [S]`` steps before the tick's, as from the tick's t0:
    the first ``shift`` steps (already past) are dropped and each mode is continued at its last velocity."""
    if not shift.any():
        return paths
    out = paths.copy()
    t_pred = paths.shape[1]
    for d in np.unique(shift[shift > 0]).tolist():
        cols = np.flatnonzero(shift == d)
        p = paths[:, :, cols]
        d = min(d, t_pred - 2)
        vel = p[:, -1] - p[:, -2]  # [K, n, 2]
        tail = p[:, -1][:, None] + np.arange(1, d + 1)[None, :, None, None] * vel[:, None]
        out[:, :, cols] = np.concatenate([p[:, d:], tail], axis=1)
    return out


class TickClock:
    """What the service remembers of time between ticks, and the rules on it.

    Attributes:
        last_tick_ns: the previous tick's time; last_anchor_ns: its t0 (``TickResult.stamp_ns``).
        last_receive_ns: receipt of the latest tracker message.
        missed_ticks: timer periods that passed with no tick.
        silence_warned: a silence (no tick, no tracks) was warned about and not yet ended.
    """

    def __init__(self, step_ns: int) -> None:
        self.step_ns = step_ns
        self.last_tick_ns: int | None = None
        self.last_anchor_ns: int | None = None
        self.last_receive_ns: int | None = None
        self.missed_ticks = 0
        self.silence_warned = False

    @staticmethod
    def jumped_back(now_ns: int, last_ns: int | None) -> bool:
        """The clock reads ``now_ns``, earlier than ``last_ns`` (None: nothing to compare)."""
        return last_ns is not None and now_ns < last_ns

    def reset(self) -> None:
        """Forget the previous tick and message (the clock went back)."""
        self.last_tick_ns = None
        self.last_anchor_ns = None
        self.last_receive_ns = None

    def on_receive(self, receive_ns: int, log: LogFn) -> None:
        """A tracker message arrived at ``receive_ns``: a warned silence ends (said)."""
        if self.silence_warned:
            self.silence_warned = False
            if self.last_receive_ns is not None:
                log(logging.INFO, f"tracks again after {(receive_ns - self.last_receive_ns) / 1e9:.1f} s")
        self.last_receive_ns = receive_ns

    def count_missed(self, now_ns: int, period_ns: int, stale_ns: int) -> int:
        """Timer periods that passed with no tick before this one at ``now_ns`` (a gap beyond ``stale_ns`` is a silence,
        not missed ticks); added to ``missed_ticks``."""
        if self.last_tick_ns is None:
            return 0
        gap = now_ns - self.last_tick_ns
        missed = int(round(gap / period_ns)) - 1
        if missed > 0 and gap <= stale_ns:
            self.missed_ticks += missed
            return missed
        return 0

    def t0_shifts(self, buffers: TrackBuffers, slots: np.ndarray, nominal_ns: int, now_ns: int, receive_ns: dict[str, int],
                  max_latency_ns: int) -> tuple[int, np.ndarray]:
        """The tick's t0 (``stamp_ns``) and, per track of ``slots [S]``, how many steps before it its own t0 is.

        Per namespace (a tracker): while it sends (a message within the last step, ``receive_ns`` per namespace) and its
        newest detection lags the nominal t0 by a step or more and at most ``max_latency_ns``, its t0 is the step that
        holds that detection; otherwise the nominal t0. The tick's t0 is the latest of them (never earlier than the
        previous tick's), so one lagging tracker alone moves the whole output back, and next to a prompt one it is
        predicted at its own t0.
        """
        buf = buffers
        step = self.step_ns
        ns_of = buf.ns_index[slots]
        t0 = np.full(len(buf.namespaces), nominal_ns, dtype=np.int64)
        if len(slots):
            newest = np.full(len(buf.namespaces), _EMPTY, dtype=np.int64)
            np.maximum.at(newest, ns_of, buf.last_stamp[slots])
            receiving = np.array([now_ns - receive_ns.get(name, now_ns - 2 * step) <= step for name in buf.namespaces])
            lag = nominal_ns - np.where(newest == _EMPTY, nominal_ns, newest)
            late = receiving & (newest != _EMPTY) & (lag >= step) & (lag <= max_latency_ns)
            t0[late] = nominal_ns - (lag[late] // step) * step
        held = np.unique(ns_of)
        stamp = int(t0[held].max()) if len(held) else nominal_ns
        if self.last_anchor_ns is not None and stamp < self.last_anchor_ns:
            back = -((self.last_anchor_ns - stamp) // -step)  # never go back: whole steps forward again
            stamp = min(stamp + back * step, nominal_ns)
        shift = np.maximum((stamp - t0[ns_of]) // step, 0)
        return stamp, shift.astype(np.int64)

    def on_tick(self, now_ns: int, stamp_ns: int, stale_ns: int, stale_tracks: int, stale_timeout_s: float, log: LogFn) -> None:
        """The tick at ``now_ns`` (t0 ``stamp_ns``) runs: a silence before it (no tick, or no tracks, for longer than
        ``stale_ns``) is warned about once; then it becomes the previous tick."""
        if self.last_tick_ns is not None and now_ns - self.last_tick_ns > stale_ns:
            self.silence_warned = True  # this warning explains the silence too
            log(logging.WARNING, f"no tick for {(now_ns - self.last_tick_ns) / 1e9:.1f} s (clock jumped forward or the node "
                f"stalled): {stale_tracks} tracks unseen for stale_timeout_s = {stale_timeout_s} s are forgotten")
        elif self.last_receive_ns is not None and now_ns - self.last_receive_ns > stale_ns and not self.silence_warned:
            self.silence_warned = True
            log(logging.WARNING, f"no tracks message for {(now_ns - self.last_receive_ns) / 1e9:.1f} s: tracks are forgotten "
                "after stale_timeout_s; predicting again when tracks arrive")
        self.last_tick_ns = now_ns
        self.last_anchor_ns = stamp_ns
