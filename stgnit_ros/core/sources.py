"""Which marker namespaces are trackers: a namespace that sends again is a source, one seen in one message is not.

The track store shares its slots fairly between the trackers (marker namespaces) that hold tracks. A stack that
makes up a namespace per message (or per marker) would, counted the same way, shrink every tracker's share to a
slot or two and push real walkers out. A namespace becomes a *source* once a later message carries it again;
until then its tracks are unconfirmed strangers that any source may replace first, and it takes no source's slot.

State is bounded: at most ``limit`` namespaces are remembered, the longest unseen forgotten first (a forgotten
source becomes a source again with its next two messages).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


class SourceNamespaces:
    """Namespaces seen in tracker messages, and which of them came back in a later message (see the module)."""

    def __init__(self, limit: int) -> None:
        self.limit = max(int(limit), 1)
        self._first_ns: dict[str, int] = {}  # namespace -> receive time of its first message (insertion = last seen)
        self._sources: set[str] = set()
        self._version = 0  # changes whenever the set of sources does
        self._cache: tuple[list[str], int, np.ndarray] | None = None  # (the names list itself, version, flags)

    def saw(self, namespaces: Iterable[str], receive_ns: int) -> None:
        """A message received at ``receive_ns`` carried ``namespaces``."""
        first = self._first_ns
        for name in set(namespaces):
            seen = first.pop(name, None)
            if seen is not None and receive_ns != seen and name not in self._sources:  # a later message (or the clock went back)
                self._sources.add(name)
                self._version += 1
            first[name] = receive_ns if seen is None else seen  # re-inserted: the dict's order is by last message
        if len(first) > self.limit:
            for name in list(first)[: len(first) - self.limit]:
                del first[name]
                if name in self._sources:
                    self._sources.discard(name)
                    self._version += 1

    def is_source(self, name: str) -> bool:
        return name in self._sources

    def sources(self, names: list[str]) -> np.ndarray:
        """``[N]`` bool: which of ``names`` are sources.

        ``names`` is the track buffers' namespace list, which only grows until it is replaced: the flags are kept
        for it and only the new names looked up, until a namespace becomes (or stops being) a source.
        """
        cache = self._cache
        if cache is not None and cache[0] is names and cache[1] == self._version and len(cache[2]) <= len(names):
            known = cache[2]
            if len(known) == len(names):
                return known
            tail = np.fromiter((n in self._sources for n in names[len(known):]), dtype=bool, count=len(names) - len(known))
            flags = np.concatenate([known, tail])
        else:
            flags = np.fromiter((n in self._sources for n in names), dtype=bool, count=len(names))
        self._cache = (names, self._version, flags)
        return flags

    def clear(self) -> None:
        self._first_ns.clear()
        self._sources.clear()
        self._version += 1
