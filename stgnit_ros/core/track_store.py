"""The track store: which observations enter the per-track rings (admission), who gets a slot when they are full
(eviction), and which detections are impossible (jump checks).

Admission. Each observation of a tracker message is checked in turn (non-finite or out-of-range position, id out
of range, no frame, a stamp too old for the window, lagging by more than ``max_latency_s``, in the future), brought
into ``global_frame`` (``core/frames.py``), and refused when older than its track's previous detection
(``stamp_out_of_order``); every refusal is counted by reason and warned about (throttled).

Load. ``max_tracks`` slots: when full, a new track may replace an unconfirmed
track (seen at one step only; its own namespace's only once it went a step
unseen) or a track of a namespace holding more than its share (capacity / held
namespaces), never an established track of a namespace within its share; the
rest is refused (``refused_new_track``) and evictions are counted
(``evicted_max_tracks``).

Jumps. A detection implying a move faster than ``max_speed_mps`` is rejected
(``impossible_jump``; ``JUMPS_TO_RESTART`` in a row restart the track), so a
glitch marker cannot move the others' predictions.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable

import numpy as np

from stgnit_ros.config import T_OBS
from stgnit_ros.core.health import Counters
from stgnit_ros.core.service_config import ServiceConfig
from stgnit_ros.core.sources import SourceNamespaces
from stgnit_ros.core.tracks import MAX_COORDINATE_M, MAX_TRACK_ID, TrackBuffers, TrackKey, TrackUpdate

#: Tracker messages whose lag is kept for ``Health.input_lag_ms``.
LAG_WINDOW = 50
#: Impossible jumps in a row after which a track restarts at the new position (the tracker re-used the id).
JUMPS_TO_RESTART = 3
#: Shortest time between two detections used for their speed (stamps of one tracker message can coincide).
MIN_JUMP_DT_NS = 50_000_000

#: ``to_global(positions [N, 2], frames [N], stamps [N], ok [N], now_ns)``: bring the ``ok`` observations into
#: ``global_frame`` in place, clearing ``ok`` where impossible (``core.frames.to_global_frame``).
ToGlobalFn = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int], None]


class TrackStore:
    """The service's tracks: :class:`~stgnit_ros.core.tracks.TrackBuffers` (``buffers``) and what is admitted to them.

    Attributes:
        buffers: the per-track rings (``max_tracks`` slots).
        receive_ns: receive time of the latest stored observation per namespace (a lagging source is told from a
            stopped one).
        observations_stored: observations written to the buffers so far (the rest is counted in ``counters``).
        lags_ms: lag of recent messages' newest stamp behind their receipt (``Health.input_lag_ms``).
    """

    def __init__(self, config: ServiceConfig, counters: Counters, step_ns: int) -> None:
        self.buffers = TrackBuffers(config.max_tracks)
        #: Namespaces that sent more than one message (trackers), ``core/sources.py``: the share is theirs.
        self.sources = SourceNamespaces(4 * config.max_tracks + 64)
        self.counters = counters
        self.step_ns = step_ns
        self.receive_ns: dict[str, int] = {}
        self.observations_stored = 0
        self.lags_ms: deque[float] = deque(maxlen=LAG_WINDOW)
        self.configure(config)

    def configure(self, config: ServiceConfig) -> None:
        """Make ``config`` current (its limits apply from the next message)."""
        self.config = config
        self.delay_ns = round(config.tick_delay_s * 1e9)

    def clear(self) -> None:
        """Forget every track (the clock went back)."""
        self.buffers.clear()
        self.receive_ns.clear()

    def ingest(self, update: TrackUpdate, receive_ns: int, to_global: ToGlobalFn) -> None:
        """One tracker message received at ``receive_ns``: its counts, deletions (DELETE, DELETEALL) and observations."""
        counters = self.counters
        counters.skipped.update(update.skipped)
        for reason, count in update.dropped.items():
            counters.reject(reason, count, "tracks message", receive_ns)
        observed = set(update.keys)
        self.sources.saw((k[0] for k in update.keys), receive_ns)
        if update.clear:
            gone = [s for s in np.flatnonzero(self.buffers.in_use) if self.buffers.key(s) not in observed]
            self.buffers.release(np.asarray(gone, dtype=np.int64))
        ended = self.buffers.find([k for k in update.ended if k not in observed])
        if (ended < 0).any():
            counters.skipped["delete_unknown_track"] += int((ended < 0).sum())
        self.buffers.release(ended[ended >= 0])
        if update.keys:
            self._store(update, receive_ns, to_global)

    def _store(self, update: TrackUpdate, receive_ns: int, to_global: ToGlobalFn) -> None:
        """Check and store the observations of ``update`` (the module docstring's admission and load rules)."""
        n = len(update.keys)
        stamps = np.asarray(update.stamps_ns, dtype=np.int64).copy()
        unstamped = stamps == 0
        if unstamped.any():
            self.counters.say_once("zero_stamp", logging.WARNING, "tracks with a zero stamp: using the receive time instead (warned once)")
            self.counters.skipped["zero_stamp"] += int(unstamped.sum())
            stamps[unstamped] = receive_ns
        if (~unstamped).any():
            self.lags_ms.append((receive_ns - int(stamps[~unstamped].max())) / 1e6)
        positions = np.asarray(update.positions, dtype=np.float64).reshape(n, 2).copy()
        ids = np.array([k[1] for k in update.keys], dtype=np.int64)
        frames = np.asarray(update.frame_ids, dtype=object)
        window_ns = (T_OBS + 1) * self.step_ns + self.delay_ns
        late_ns = round(self.config.max_latency_s * 1e9)
        checks = [
            ("non_finite_position", ~np.isfinite(positions).all(axis=1), "NaN or inf position"),
            ("position_out_of_range", ~(np.abs(positions) <= MAX_COORDINATE_M).all(axis=1), f"|x| or |y| above {MAX_COORDINATE_M:g} m"),
            ("id_out_of_range", (ids < 0) | (ids > MAX_TRACK_ID), f"track id outside [0, {MAX_TRACK_ID}]"),
            ("empty_frame_id", frames == "", "marker without header.frame_id"),
            ("stamp_too_old", stamps < receive_ns - window_ns, "stamp older than the history window"),
            ("stamp_too_late", stamps < receive_ns - late_ns,
             f"stamp lags the clock by more than max_latency_s = {self.config.max_latency_s} s (this message's newest by "
             f"{self.lags_ms[-1] / 1e3 if self.lags_ms else 0.0:.2f} s; clocks of two machines, or a slow pipeline?)"),
            ("stamp_in_future", stamps > receive_ns + self.step_ns, "stamp ahead of the clock (use_sim_time mismatch?)"),
        ]
        ok = np.ones(n, dtype=bool)
        for reason, bad, detail in checks:
            bad = bad & ok
            self.counters.reject(reason, int(bad.sum()), detail, receive_ns)
            ok &= ~bad
        to_global(positions, frames, stamps, ok, receive_ns)
        keep = np.flatnonzero(ok)
        keys = [update.keys[i] for i in keep]
        buf = self.buffers
        slots = buf.find(keys)
        held = slots >= 0
        late = np.zeros(len(keep), dtype=bool)
        late[held] = stamps[keep[held]] < buf.last_stamp[slots[held]]
        self.counters.reject("stamp_out_of_order", int(late.sum()), "stamp older than the track's previous detection", receive_ns)
        jump = self._jumps(slots, stamps[keep], positions[keep], held & ~late, receive_ns)
        new = np.flatnonzero(~held)
        if len(new):
            slots[new] = self._create_slots([keys[i] for i in new], receive_ns, protect=slots[held])
        use = ~late & ~jump & (slots >= 0)
        idx = keep[use]
        buf.observe(slots[use], stamps[idx], positions[idx])
        self.observations_stored += len(idx)
        for k in np.unique(buf.ns_index[slots[use]]).tolist():
            self.receive_ns[buf.namespaces[k]] = receive_ns
        if len(self.receive_ns) > 2 * len(buf.namespaces) + 16:  # a tracker that makes up namespaces
            self.receive_ns = {name: self.receive_ns[name] for name in buf.namespaces if name in self.receive_ns}

    def _jumps(self, slots: np.ndarray, stamps: np.ndarray, positions: np.ndarray, check: np.ndarray, now_ns: int) -> np.ndarray:
        """``[N]`` bool: detections of held tracks (``check``) implying a speed above ``max_speed_mps`` (rejected).

        After ``JUMPS_TO_RESTART`` in a row a track restarts at the new position instead (its ring is emptied).
        """
        buf = self.buffers
        jump = np.zeros(len(slots), dtype=bool)
        rows = np.flatnonzero(check)
        if not len(rows):
            return jump
        s = slots[rows]
        dt = np.maximum(stamps[rows] - buf.last_stamp[s], MIN_JUMP_DT_NS) * 1e-9
        speed = np.linalg.norm(positions[rows] - buf.last_position[s], axis=1) / dt
        fast = speed > self.config.max_speed_mps  # NaN (no previous position) is not fast
        if not fast.any():
            return jump
        buf.jumps[s[fast]] += 1
        restart = fast & (buf.jumps[s] >= JUMPS_TO_RESTART)
        if restart.any():
            buf.reset(s[restart])
            self.counters.skipped["track_restarted"] += int(restart.sum())
            self.counters.warn("track_restarted", f"{int(restart.sum())} tracks jumped {JUMPS_TO_RESTART} times in a row: "
                               "restarted at the new position (the tracker re-used their ids?)", now_ns)
        rejected = fast & ~restart
        jump[rows[rejected]] = True
        self.counters.reject("impossible_jump", int(rejected.sum()),
                    f"a detection implies a move faster than max_speed_mps = {self.config.max_speed_mps} m/s "
                    f"(fastest {float(speed[rejected].max()) if rejected.any() else 0.0:.3g} m/s)", now_ns)
        return jump

    def _create_slots(self, keys: list[TrackKey], now_ns: int, protect: np.ndarray) -> np.ndarray:
        """Slots for new tracks (``[N]``, -1 where refused); when full, evicts per the module's load policy,
        never the ``protect`` slots (tracks observed in the same message)."""
        buf = self.buffers
        slots = np.full(len(keys), -1, dtype=np.int64)
        by_ns: dict[str, list[int]] = {}
        for i, key in enumerate(keys):
            by_ns.setdefault(key[0], []).append(i)
        refused = 0
        for ns, members in by_ns.items():
            needed = len(members) - int((~buf.in_use).sum())
            if needed > 0:
                self._evict_for(ns, needed, now_ns, protect)
            made = buf.create([keys[i] for i in members])
            slots[np.asarray(members[: len(made)], dtype=np.int64)] = made
            refused += len(members) - len(made)
        self.counters.reject("refused_new_track", refused, f"max_tracks = {buf.capacity} is full of established tracks (or of "
                    "tracks of a namespace within its share): new tracks refused", now_ns)
        return slots

    def _evict_for(self, ns: str, needed: int, now_ns: int, protect: np.ndarray) -> None:
        """Free up to ``needed`` slots for new tracks of namespace ``ns``.

        Candidates, in this order: unconfirmed tracks of namespaces seen in one message only (``core/sources.py``:
        they count as no tracker in the shares, and take only each other's slots), unconfirmed tracks of namespaces
        over their share
        (capacity / held namespaces), ``ns``'s own unconfirmed tracks unseen for a step,
        then established tracks of namespaces over their share; an over-share namespace
        gives up at most its excess, and ``ns`` takes others' slots only while within its share.
        """
        buf = self.buffers
        held = np.flatnonzero(buf.in_use)
        if not len(held):
            return
        names = np.asarray(buf.namespaces, dtype=object)
        ns_of = buf.ns_index[held]
        source = self.sources.sources(buf.namespaces)  # namespaces seen in one message only are no trackers
        own_source = self.sources.is_source(ns)
        counts = np.where(source, np.bincount(ns_of, minlength=len(names)), 0)
        own = buf._ns_lookup.get(ns, -1)
        n_active = int((counts > 0).sum()) + (own_source and (own < 0 or counts[own] == 0))
        share = max(buf.capacity // max(n_active, 1), 1)
        own_count = int(counts[own]) if own >= 0 else 0
        excess = np.maximum(counts - share, 0)
        if own >= 0:
            excess[own] = 0
        if own_count >= share:
            excess[:] = 0  # over its own share: it may only replace its own unconfirmed tracks
        established = buf.established(self.step_ns)[held]
        unseen_step = now_ns - buf.last_stamp[held] >= self.step_ns
        free_to_take = np.ones(len(held), dtype=bool)
        free_to_take[np.isin(held, protect)] = False
        tier = np.full(len(held), 9)
        over = excess[ns_of] > 0
        tier[over & ~established] = 0
        tier[(ns_of == own) & ~established & unseen_step] = 1
        tier[over & established] = 2
        tier[~source[ns_of] & ~established] = -1  # a one-message namespace's tracks go first, to anyone
        if not own_source:
            tier[tier >= 0] = 9  # a namespace's first message takes no tracker's slot
        cand = np.flatnonzero(free_to_take & (tier < 9))
        if not len(cand):
            return
        cand = cand[np.lexsort((buf.last_stamp[held[cand]], tier[cand]))]
        # an over-share namespace gives up at most its excess (rank within its namespace < excess)
        cand_ns = ns_of[cand]
        order = np.argsort(cand_ns, kind="stable")
        sorted_ns = cand_ns[order]
        first = np.searchsorted(sorted_ns, sorted_ns, side="left")
        rank = np.empty(len(cand), dtype=np.int64)
        rank[order] = np.arange(len(cand)) - first
        limited = (tier[cand] == -1) | (tier[cand] == 1) | (rank < excess[cand_ns])
        victims = held[cand[limited][:needed]]
        if len(victims):
            detail = (f"max_tracks = {buf.capacity} is full: forgot unconfirmed tracks or those of a namespace over its "
                      f"share ({share} of {n_active} namespaces) for new tracks of '{ns}'")
            self.counters.reject("evicted_max_tracks", len(victims), detail, now_ns)
            buf.release(victims)
