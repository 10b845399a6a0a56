"""Map conversion on its own thread, so a 4000 x 4000 grid never holds up the tick.

The executor thread only hands the message over (:meth:`MapWorker.submit`); the
worker converts it (grid -> obstacle points, the slow part) and installs the
result through a short call the node runs under its state lock. Only the
latest message waits: one that arrives while another waits replaces it (the
replaced one is counted by the caller's ``superseded`` callback).

:meth:`MapWorker.cancel` (the node calls it on deactivate) and :meth:`MapWorker.stop`
(cleanup, shutdown) drop the waiting message and the result of the conversion in
progress: once they return, nothing submitted before them is installed (counted
in ``discarded``; the map topic is latched, so activating again receives it anew).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any


class MapWorker:
    """One daemon thread: ``convert(msg, receive_ns)`` off the executor, then ``install(result, receive_ns)``.

    ``install`` runs under the worker's install lock, so :meth:`cancel` and :meth:`stop` must not be called
    while holding a lock that ``install`` takes.
    """

    def __init__(
        self,
        convert: Callable[[Any, int], Any],
        install: Callable[[Any, int], None],
        superseded: Callable[[int], None],
        name: str = "stgnit_map_worker",
    ) -> None:
        self._convert = convert
        self._install = install
        self._superseded = superseded
        self._cond = threading.Condition()
        #: Held while a result is checked and installed: :meth:`cancel` waits for an install under way.
        self._install_lock = threading.RLock()
        self._pending: tuple[Any, int, int] | None = None
        #: Bumped by :meth:`cancel`: a conversion of an older generation is not installed.
        self._generation = 0
        self._stop = False
        self.busy = False
        #: Maps converted and installed; ``discarded``: maps dropped by :meth:`cancel` / :meth:`stop` (waiting or in flight).
        self.converted = 0
        self.discarded = 0
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def thread_id(self) -> int | None:
        """``threading.get_ident()`` of the worker thread (conversions run there)."""
        return self._thread.ident

    def submit(self, msg: Any, receive_ns: int) -> None:
        """Queue ``msg`` for conversion; a message still waiting is replaced (and counted)."""
        with self._cond:
            if self._stop:
                return
            if self._pending is not None:
                self._superseded(receive_ns)
            self._pending = (msg, int(receive_ns), self._generation)
            self._cond.notify()

    def idle(self) -> bool:
        """Nothing waiting and nothing being converted."""
        with self._cond:
            return self._pending is None and not self.busy

    def cancel(self) -> None:
        """Drop the waiting message and the result of the conversion in progress (it finishes, uninstalled).

        When this returns, no install of a message submitted before it happens (an install already under way is
        waited for).
        """
        with self._install_lock, self._cond:
            self._drop_locked()

    def _drop_locked(self) -> None:
        if self._pending is not None:
            self.discarded += 1
            self._pending = None
        if self.busy:
            self.discarded += 1
        self._generation += 1

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
                msg, receive_ns, generation = self._pending
                self._pending = None
                self.busy = True
            try:
                result = self._convert(msg, receive_ns)
                with self._install_lock:
                    with self._cond:
                        current = generation == self._generation and not self._stop
                    if current:
                        self._install(result, receive_ns)
                        self.converted += 1
            finally:
                with self._cond:
                    self.busy = False
                    self._cond.notify_all()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop: nothing waiting or in progress is installed after this; waits up to ``timeout_s`` for the thread."""
        with self._install_lock, self._cond:
            self._stop = True
            self._drop_locked()
            self._cond.notify_all()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
