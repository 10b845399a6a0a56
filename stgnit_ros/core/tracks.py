"""Track input: what one tracker message says (:class:`TrackUpdate`) and the per-track rings (:class:`TrackBuffers`)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from stgnit_ros.config import T_OBS

#: Detections kept per track: the full 3.2 s history of a tracker of up to 80 Hz.
RING_SIZE = 256
#: Largest accepted track id (ids must fit an int32 marker id and a uint32 point field).
MAX_TRACK_ID = 2**31 - 1
#: Largest accepted |x| or |y| of a detection (m): any Earth-bound frame, UTM included; beyond it is a tracker error.
MAX_COORDINATE_M = 1e7
#: Namespace selector meaning "every namespace".
ALL_NAMESPACES = "*"
#: Ways :meth:`TrackBuffers.history` puts detections on the grid's instants (the ``history_sampling`` parameter).
HISTORY_SAMPLING = ("interpolate", "latest")
#: Default tolerance (ns) of the ``"interpolate"`` sampling: half a 0.4 s step.
HISTORY_TOLERANCE_NS = 200_000_000
#: Stamp of an empty ring entry.
_EMPTY = np.iinfo(np.int64).min

TrackKey = tuple[str, int]


class BadMessage(ValueError):
    """An input message that cannot be used; ``reason`` is its counter name."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


@dataclass
class TrackUpdate:
    """What one tracker message says, as arrays (``N`` observations).

    Attributes:
        keys: ``[N]`` track keys ``(namespace, id)``.
        positions: ``[N, 2]`` positions in metres in ``frame_ids``.
        stamps_ns: ``[N]`` int64 detection stamps; 0 = unstamped (the receive time is used).
        frame_ids: ``[N]`` frame of each observation.
        ended: keys of tracks that ended (DELETE) and were not observed again in the message.
        clear: forget every track not in ``keys`` (DELETEALL).
        dropped: bad parts of the message by reason (counted, warned about).
        skipped: parts that are legitimately not pedestrians (counted only).
    """

    keys: list[TrackKey]
    positions: np.ndarray
    stamps_ns: np.ndarray
    frame_ids: list[str]
    ended: list[TrackKey] = field(default_factory=list)
    clear: bool = False
    dropped: Counter = field(default_factory=Counter)
    skipped: Counter = field(default_factory=Counter)

    @classmethod
    def observations(cls, ids: np.ndarray, positions: np.ndarray, stamp_ns: int, frame_id: str, namespace: str = "") -> TrackUpdate:
        """All tracks observed at one stamp: ``ids [N]``, ``positions [N, 2]``."""
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        return cls(
            keys=[(namespace, int(i)) for i in ids],
            positions=np.asarray(positions, dtype=np.float64).reshape(len(ids), 2),
            stamps_ns=np.full(len(ids), int(stamp_ns), dtype=np.int64),
            frame_ids=[frame_id] * len(ids),
        )


class TrackBuffers:
    """Per-track rings of the latest ``RING_SIZE`` detections (stamp + position), fixed capacity.

    Attributes:
        positions: ``[C, RING_SIZE, 2]``; stamps: ``[C, RING_SIZE]`` int64 (``_EMPTY`` = none).
        head: ``[C]`` detections written per slot (the ring position is ``head % RING_SIZE``).
        last_stamp: ``[C]`` latest accepted stamp per slot; first_stamp: ``[C]`` the earliest.
        last_position: ``[C, 2]`` position of the latest detection.
        jumps: ``[C]`` impossible jumps rejected in a row (the service restarts a track after a few).
        ids: ``[C]`` track id; ns_index: ``[C]`` index into ``namespaces``; in_use: ``[C]`` bool.
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.positions = np.full((capacity, RING_SIZE, 2), np.nan)
        self.stamps = np.full((capacity, RING_SIZE), _EMPTY, dtype=np.int64)
        self.head = np.zeros(capacity, dtype=np.int64)
        self.last_stamp = np.full(capacity, _EMPTY, dtype=np.int64)
        self.first_stamp = np.full(capacity, _EMPTY, dtype=np.int64)
        self.last_position = np.full((capacity, 2), np.nan)
        self.jumps = np.zeros(capacity, dtype=np.int64)
        self.ids = np.zeros(capacity, dtype=np.int64)
        self.ns_index = np.zeros(capacity, dtype=np.int64)
        self.in_use = np.zeros(capacity, dtype=bool)
        self.namespaces: list[str] = []
        self._ns_lookup: dict[str, int] = {}
        self._slot_of: dict[TrackKey, int] = {}

    def __len__(self) -> int:
        return len(self._slot_of)

    def key(self, slot: int) -> TrackKey:
        return (self.namespaces[self.ns_index[slot]], int(self.ids[slot]))

    def find(self, keys: list[TrackKey]) -> np.ndarray:
        """``[N]`` slot of each key, -1 where not held."""
        return np.array([self._slot_of.get(k, -1) for k in keys], dtype=np.int64)

    def create(self, keys: list[TrackKey]) -> np.ndarray:
        """New slots for ``keys`` (not held, distinct); as many as there are free slots."""
        if len(self.namespaces) > 2 * self.capacity + 16:
            self._compact_namespaces()
        free = np.flatnonzero(~self.in_use)[: len(keys)]
        for slot, key in zip(free, keys):
            if key[0] not in self._ns_lookup:
                self._ns_lookup[key[0]] = len(self.namespaces)
                self.namespaces.append(key[0])
            self._slot_of[key] = int(slot)
            self.ns_index[slot] = self._ns_lookup[key[0]]
            self.ids[slot] = key[1]
        self.in_use[free] = True
        return free

    def _compact_namespaces(self) -> None:
        """Forget namespaces no held track uses (a tracker that makes up namespaces cannot grow the list)."""
        used = np.flatnonzero(self.in_use)
        kept = np.unique(self.ns_index[used])
        remap = np.full(len(self.namespaces), -1, dtype=np.int64)
        remap[kept] = np.arange(len(kept))
        self.ns_index[used] = remap[self.ns_index[used]]
        self.namespaces = [self.namespaces[i] for i in kept]
        self._ns_lookup = {name: k for k, name in enumerate(self.namespaces)}

    def release(self, slots: np.ndarray) -> None:
        """Forget the tracks in ``slots [N]``."""
        slots = np.asarray(slots, dtype=np.int64)
        for slot in slots:
            del self._slot_of[self.key(slot)]
        self.in_use[slots] = False
        self.reset(slots)

    def reset(self, slots: np.ndarray) -> None:
        """Empty the rings of ``slots [N]`` (the tracks stay held, with no detection)."""
        slots = np.asarray(slots, dtype=np.int64)
        self.positions[slots] = np.nan
        self.stamps[slots] = _EMPTY
        self.head[slots] = 0
        self.last_stamp[slots] = _EMPTY
        self.first_stamp[slots] = _EMPTY
        self.last_position[slots] = np.nan
        self.jumps[slots] = 0

    def established(self, step_length_ns: int) -> np.ndarray:
        """``[C]`` bool: held tracks whose detections span at least one step (seen at two or more steps)."""
        return self.in_use & (self.first_stamp != _EMPTY) & (self.last_stamp - self.first_stamp >= step_length_ns)

    def clear(self) -> None:
        self.release(np.flatnonzero(self.in_use))

    def observe(self, slots: np.ndarray, stamps: np.ndarray, positions: np.ndarray) -> None:
        """Append one detection to each of the distinct ``slots [N]`` (``stamps [N]``, ``positions [N, 2]``)."""
        ring = self.head[slots] % RING_SIZE
        self.positions[slots, ring] = positions
        self.stamps[slots, ring] = stamps
        self.head[slots] += 1
        newest = stamps >= self.last_stamp[slots]
        self.last_position[slots[newest]] = positions[newest]
        self.last_stamp[slots] = np.maximum(self.last_stamp[slots], stamps)
        self.first_stamp[slots] = np.where(self.first_stamp[slots] == _EMPTY, stamps, np.minimum(self.first_stamp[slots], stamps))
        self.jumps[slots] = 0

    def history(self, slots: np.ndarray, t0_end_ns: int, step_length_ns: int, sampling: str = "interpolate",
                tolerance_ns: int = HISTORY_TOLERANCE_NS) -> np.ndarray:
        """``[T_OBS, N, 2]``: each track's position at the grid instants ``t0_end_ns - (T_OBS - 1 - j) * step``
        (NaN = a gap).

        ``sampling`` (:data:`HISTORY_SAMPLING`):

        - ``"interpolate"``: from the detections nearest each instant, so a tracker at any rate (7 Hz, 13 Hz,
          jittered stamps) gives the positions at the grid's times. A detection at the instant is taken as is;
          else the detections just before and after it are interpolated linearly, when one of them is at most
          ``tolerance_ns`` away and they are at most ``3 * tolerance_ns`` apart (a 2.5 Hz tracker with jitter);
          else the nearest detection within ``tolerance_ns`` on one side is extrapolated linearly from the one
          next to it on that side (at most ``3 * tolerance_ns`` apart), or taken as is when there is no such one
          (a track's first detection); otherwise the instant is a gap.
          Detections up to ``tolerance_ns`` after ``t0_end_ns`` count (the tick runs after t0). A tracker at
          2.5 Hz stamped on the grid gets exactly the ``"latest"`` histories.
        - ``"latest"``: the latest detection in each step ``(instant - step, instant]``, at whatever time in the
          step it was made.

        Equal stamps of one track: the first written wins. Cost linear in the detections near the window (a sort
        of those only), so thousands of held tracks seen once cost little.
        """
        if sampling == "latest":
            return self._history_latest(slots, t0_end_ns, step_length_ns)
        if sampling != "interpolate":
            raise ValueError(f"history sampling {sampling!r} is not one of {list(HISTORY_SAMPLING)}")
        slots = np.asarray(slots, dtype=np.int64)
        n, t0, tol = len(slots), int(t0_end_ns), int(tolerance_ns)
        instants = t0 - (T_OBS - 1 - np.arange(T_OBS, dtype=np.int64)) * int(step_length_ns)  # [T_OBS]
        lo, hi = int(instants[0]) - 4 * tol, t0 + tol
        stamps = self.stamps[slots]  # [N, R]
        n_idx, r_idx = np.nonzero((stamps != _EMPTY) & (stamps >= lo) & (stamps <= hi))
        hist = np.full((n, T_OBS, 2), np.nan)
        if len(n_idx) == 0:
            return hist.transpose(1, 0, 2)
        st = stamps[n_idx, r_idx]
        age = (self.head[slots][n_idx] - 1 - r_idx) % RING_SIZE  # 0 = the latest written
        span = hi - lo + 1
        key = n_idx * span + (st - lo)  # by track, then stamp (fits int64: span < 2**33, tracks < 2**20)
        order = np.argsort(key * RING_SIZE + (RING_SIZE - 1 - age))  # equal stamps: the first written first
        key, r_s = key[order], r_idx[order]
        first = np.ones(len(order), dtype=bool)
        first[1:] = key[1:] != key[:-1]
        key, r_s = key[first], r_s[first]
        n_s = key // span
        st_s = key - n_s * span + lo
        pos = self.positions[slots[n_s], r_s]  # [M, 2], sorted by (track, stamp)
        m = len(key)
        track = np.arange(n, dtype=np.int64)[:, None]  # [N, 1]
        a = np.searchsorted(key, track * span + (instants - lo)[None, :], side="right") - 1  # [N, T]: latest <= instant

        def at(i: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """(the detection index, clipped; whether it is one of this track's)"""
            c = np.clip(i, 0, m - 1)
            return c, (i >= 0) & (i < m) & (n_s[c] == track)

        (a, a_ok), (b, b_ok) = at(a), at(a + 1)
        (a2, a2_ok), (b2, b2_ok) = at(a - 1), at(a + 2)
        g = instants[None, :]
        ta, tb = st_s[a], st_s[b]
        near_a, near_b = a_ok & (g - ta <= tol), b_ok & (tb - g <= tol)
        exact = a_ok & (ta == g)
        inter = ~exact & (near_a | near_b) & a_ok & b_ok & (tb - ta <= 3 * tol)
        back = ~exact & ~inter & near_a & a2_ok & (ta - st_s[a2] <= 3 * tol)
        fwd = ~exact & ~inter & ~near_a & near_b & b2_ok & (st_s[b2] - tb <= 3 * tol)
        hold_a = ~exact & ~inter & ~back & near_a
        hold_b = ~exact & ~inter & ~fwd & ~near_a & near_b

        def frac(num: np.ndarray, den: np.ndarray) -> np.ndarray:
            return (num / np.where(den == 0, 1, den))[..., None]

        pa, pb = pos[a], pos[b]  # [N, T, 2]
        out = np.where((exact | hold_a)[..., None], pa, np.nan)
        out = np.where(hold_b[..., None], pb, out)
        out = np.where(inter[..., None], pa + (pb - pa) * frac(g - ta, tb - ta), out)
        out = np.where(back[..., None], pa + (pa - pos[a2]) * frac(g - ta, ta - st_s[a2]), out)
        out = np.where(fwd[..., None], pb + (pos[b2] - pb) * frac(g - tb, st_s[b2] - tb), out)
        return out.transpose(1, 0, 2)

    def _history_latest(self, slots: np.ndarray, t0_end_ns: int, step_length_ns: int) -> np.ndarray:
        """:meth:`history` with ``sampling="latest"``."""
        slots = np.asarray(slots, dtype=np.int64)
        n = len(slots)
        stamps = self.stamps[slots]  # [N, R]
        back = (int(t0_end_ns) - stamps) // step_length_ns  # 0 = the t0 step
        n_idx, r_idx = np.nonzero((stamps != _EMPTY) & (stamps <= t0_end_ns) & (back < T_OBS))
        hist = np.full((n, T_OBS, 2), np.nan)
        if len(n_idx):
            j = T_OBS - 1 - back[n_idx, r_idx]
            st = stamps[n_idx, r_idx]
            age = (self.head[slots][n_idx] - 1 - r_idx) % RING_SIZE  # 0 = the latest written
            order = np.lexsort((age, st, j, n_idx))  # within (track, step): by stamp, then the first written last
            key = (n_idx * T_OBS + j)[order]
            last = order[np.append(key[1:] != key[:-1], True)]
            hist[n_idx[last], j[last]] = self.positions[slots[n_idx[last]], r_idx[last]]
        return hist.transpose(1, 0, 2)
