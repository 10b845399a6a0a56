"""Output track ids: one per track lifetime, unique among the tracks held, never reused while still in use downstream.

A tracker's ids are unique only within its own marker namespace (two trackers both number from 1), and a
tracker may give an ended track's id to a new person. The outputs therefore carry an id of their own
(``predicted_points`` field ``track_id``, the typed output's ``track_id``), assigned here:

- a track keeps its output id from its first published tick for as long as it is held (the same buffer slot,
  the same source id, the same first detection): a restarted track (a tracker that re-used the id, a
  track forgotten and seen again) is a new track with a new output id;
- output ids come from a counter (1, 2, ...); at the end of the range it wraps, skipping every id still held
  and every id released less than ``hold_ns`` ago, so an id that was in a cloud or a planner's copy of it
  is not given to another person within that time.

The allocator works on buffer slots (``core/tracks.py``): ``[C]`` arrays, vectorised over the tracks of a tick.
"""

from __future__ import annotations

import numpy as np

#: Largest output id: it must fit an int32 (marker ids) and a uint32 (the cloud's ``track_id``).
MAX_OUTPUT_ID = 2**31 - 1
#: Stamp meaning "no epoch" (no track assigned to the slot).
_NONE = np.iinfo(np.int64).min


class OutputIds:
    """Output ids of the tracks in ``capacity`` buffer slots (see the module docstring).

    Attributes:
        ids: ``[C]`` int64 output id of the track last assigned in each slot (0 = none).
        epoch: ``[C]`` int64 first-detection stamp of that track (with ``source``, tells a new track in the slot).
        source: ``[C]`` int64 its source (tracker) id.
        last_used_ns: ``[C]`` int64 last time the id was handed out (published).
    """

    def __init__(self, capacity: int, hold_ns: int, first: int = 1, last: int = MAX_OUTPUT_ID) -> None:
        if not 1 <= first < last <= MAX_OUTPUT_ID:
            raise ValueError(f"output id range [{first}, {last}] must lie in [1, {MAX_OUTPUT_ID}]")
        self.capacity = capacity
        self.hold_ns = int(hold_ns)
        self.first, self.last = int(first), int(last)
        self.ids = np.zeros(capacity, dtype=np.int64)
        self.epoch = np.full(capacity, _NONE, dtype=np.int64)
        self.source = np.full(capacity, -1, dtype=np.int64)
        self.last_used_ns = np.zeros(capacity, dtype=np.int64)
        self._next = self.first
        self._retired = np.zeros(0, dtype=np.int64)  # ids given up, not to be handed out before _retired_until
        self._retired_until = np.zeros(0, dtype=np.int64)
        #: Output ids handed out so far.
        self.assigned = 0

    def assign(self, slots: np.ndarray, source_ids: np.ndarray, epochs: np.ndarray, now_ns: int) -> np.ndarray:
        """``[N]`` output ids of the tracks in the distinct ``slots [N]`` (their ``source_ids [N]``, first-detection
        stamps ``epochs [N]``) at ``now_ns``: the id they had, or a fresh one for a track new to its slot."""
        slots = np.asarray(slots, dtype=np.int64).reshape(-1)
        source_ids = np.asarray(source_ids, dtype=np.int64).reshape(-1)
        epochs = np.asarray(epochs, dtype=np.int64).reshape(-1)
        held = self.ids[slots] > 0
        same = held & (self.epoch[slots] == epochs) & (self.source[slots] == source_ids)
        new = slots[~same]
        if len(new):
            self._retire(new[self.ids[new] > 0], now_ns)
            self.ids[new] = 0
            self.ids[new] = self._fresh(len(new), now_ns)
            self.epoch[new] = epochs[~same]
            self.source[new] = source_ids[~same]
            self.assigned += len(new)
        self.last_used_ns[slots] = now_ns
        return self.ids[slots].copy()

    def release(self, slots: np.ndarray, now_ns: int) -> None:
        """The tracks in ``slots [N]`` are gone: their ids are kept from reuse for ``hold_ns`` after their last use."""
        slots = np.asarray(slots, dtype=np.int64).reshape(-1)
        slots = slots[self.ids[slots] > 0]
        self._retire(slots, now_ns)
        self.ids[slots] = 0
        self.epoch[slots] = _NONE
        self.source[slots] = -1

    def clear(self) -> None:
        """Forget every slot's track (a clock jump cleared the buffers); their ids stay out of reuse as usual."""
        used = np.flatnonzero(self.ids > 0)
        self._retire(used, int(self.last_used_ns[used].max()) if len(used) else 0)
        self.ids[:] = 0
        self.epoch[:] = _NONE
        self.source[:] = -1

    def _retire(self, slots: np.ndarray, now_ns: int) -> None:
        if not len(slots):
            return
        until = np.maximum(self.last_used_ns[slots], 0) + self.hold_ns
        keep = self._retired_until > now_ns
        self._retired = np.concatenate([self._retired[keep], self.ids[slots]])
        self._retired_until = np.concatenate([self._retired_until[keep], until])

    def _fresh(self, n: int, now_ns: int) -> np.ndarray:
        """``n`` ids from the counter, skipping ids held or retired less than ``hold_ns`` ago (only near a wrap)."""
        keep = self._retired_until > now_ns
        self._retired, self._retired_until = self._retired[keep], self._retired_until[keep]
        blocked = np.concatenate([self.ids[self.ids > 0], self._retired])
        span = self.last - self.first + 1
        if n + len(blocked) > span:
            raise RuntimeError(f"no free output ids: {len(blocked)} held or held back in a range of {span}")
        candidates = self.first + (self._next - self.first + np.arange(n + len(blocked), dtype=np.int64)) % span
        free = candidates[~np.isin(candidates, blocked)][:n]
        self._next = self.first + (int(free[-1]) - self.first + 1) % span if n else self._next
        return free


class PublishedTracks:
    """The tracks of each tick's outputs by output id, and those withdrawn since the previous tick.

    ``update`` takes the tick's published tracks (model and fallback paths): their slots, source namespaces and
    ids and first-detection stamps, assigns their output ids (:class:`OutputIds`) and returns them with the
    tracks published at the previous tick and not now (whose markers are to be deleted). A track whose
    source key is still published under a new output id (it restarted) is not withdrawn: its markers are
    replaced, not deleted.
    """

    def __init__(self, capacity: int, hold_ns: int) -> None:
        self.ids = OutputIds(capacity, hold_ns)
        self._out = np.zeros(0, dtype=np.int64)
        self._namespaces = np.zeros(0, dtype=object)
        self._sources = np.zeros(0, dtype=np.int64)

    def update(self, slots: np.ndarray, namespaces: np.ndarray, source_ids: np.ndarray, epochs: np.ndarray,
               now_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(out_ids [N], withdrawn_out [W], withdrawn_namespaces [W], withdrawn_sources [W])`` for the distinct
        ``slots [N]`` published now (``namespaces [N]`` object, ``source_ids [N]``, ``epochs [N]``)."""
        out = self.ids.assign(slots, source_ids, epochs, now_ns)
        namespaces = np.asarray(namespaces, dtype=object).reshape(-1)
        source_ids = np.asarray(source_ids, dtype=np.int64).reshape(-1)
        gone = np.flatnonzero(~np.isin(self._out, out))
        if len(gone):  # the few withdrawn ones: drop those whose source key is published again under a new id
            now = set(zip(namespaces.tolist(), source_ids.tolist()))
            gone = gone[[(n, i) not in now for n, i in zip(self._namespaces[gone].tolist(), self._sources[gone].tolist())]]
        withdrawn = self._out[gone], self._namespaces[gone], self._sources[gone]
        self._out, self._namespaces, self._sources = out, namespaces, source_ids
        return (out, *withdrawn)

    def clear(self) -> None:
        """Forget everything published (a clock jump cleared the tracks); ids stay out of reuse as usual."""
        self.ids.clear()
        self._out = np.zeros(0, dtype=np.int64)
        self._namespaces = np.zeros(0, dtype=object)
        self._sources = np.zeros(0, dtype=np.int64)
