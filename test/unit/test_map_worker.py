"""The map worker's behaviours, driven by events (no sleeps, no wall-clock bounds): conversion off the submitting
thread, the latest map wins (superseded ones dropped and counted), nothing submitted before a cancel or stop is
installed afterwards."""

from __future__ import annotations

import threading
from typing import Any

import pytest

from stgnit_ros.ros.map_worker import MapWorker

#: Generous bound on waiting for an event the worker must set; only a broken worker ever waits this long.
WAIT_S = 5.0


class GatedConversion:
    """``convert`` / ``install`` / ``superseded`` for a :class:`MapWorker`: each conversion signals ``started`` and
    then waits for ``gate`` before it returns, so a test holds a conversion in flight as long as it likes."""

    def __init__(self) -> None:
        self.gate = threading.Event()
        self.started = threading.Event()
        self._installs = threading.Condition()
        self.converted: list[tuple[Any, int]] = []  # (msg, thread id) per conversion started
        self.installed: list[tuple[Any, int]] = []  # (result, receive_ns)
        self.superseded: list[int] = []
        self.gate_timeouts = 0

    def convert(self, msg: Any, receive_ns: int) -> Any:
        self.converted.append((msg, threading.get_ident()))
        self.started.set()
        if not self.gate.wait(WAIT_S):
            self.gate_timeouts += 1
        return f"converted {msg}"

    def install(self, result: Any, receive_ns: int) -> None:
        with self._installs:
            self.installed.append((result, receive_ns))
            self._installs.notify_all()

    def wait_installed(self, n: int) -> bool:
        """True once ``n`` results are installed (False after ``WAIT_S``)."""
        with self._installs:
            return self._installs.wait_for(lambda: len(self.installed) >= n, WAIT_S)

    def worker(self) -> MapWorker:
        return MapWorker(self.convert, self.install, self.superseded.append)


@pytest.fixture
def gated():
    conv = GatedConversion()
    worker = conv.worker()
    try:
        yield conv, worker
    finally:
        conv.gate.set()
        worker.stop()


def test_conversion_runs_off_the_submitting_thread(gated) -> None:
    """Catches a worker that converts inside ``submit`` (on the executor's thread, which also runs the tick): the
    conversion would run on this thread, and ``submit`` would only return once the gate timed out."""
    conv, worker = gated
    worker.submit("m1", 1)
    returned_while_gated = not conv.gate.is_set()  # submit came back while the conversion cannot finish
    assert conv.started.wait(WAIT_S)
    assert not worker.idle()  # in flight on the worker thread
    conv.gate.set()
    assert conv.wait_installed(1)
    (_, thread_id), = conv.converted
    assert thread_id != threading.get_ident()
    assert thread_id == worker.thread_id
    assert returned_while_gated and conv.gate_timeouts == 0
    assert conv.installed == [("converted m1", 1)] and worker.converted == 1


def test_the_latest_map_wins_and_superseded_ones_are_counted(gated) -> None:
    """Catches a worker that keeps the first waiting map (or queues all of them), or does not count the replaced ones:
    with m1 in flight, m2, m3 and m4 arrive; only m4 is converted next and m2, m3 are reported superseded."""
    conv, worker = gated
    worker.submit("m1", 1)
    assert conv.started.wait(WAIT_S)
    conv.started.clear()
    for i in (2, 3, 4):
        worker.submit(f"m{i}", i)
    assert conv.superseded == [3, 4]  # m2 replaced when m3 came, m3 when m4 came (the receive time of the newcomer)
    conv.gate.set()
    assert conv.wait_installed(2)
    assert _wait_idle(worker)
    assert [msg for msg, _ in conv.converted] == ["m1", "m4"]
    assert [r for r, _ in conv.installed] == ["converted m1", "converted m4"]
    assert worker.converted == 2 and worker.discarded == 0


@pytest.mark.parametrize("how", ["cancel", "stop"])
def test_a_conversion_in_flight_at_cancel_or_stop_is_not_installed(how: str) -> None:
    """Catches a worker that installs the result of a conversion that began before ``cancel`` (the node's deactivate)
    or ``stop`` (cleanup, shutdown), or that still converts the map that was waiting then."""
    conv = GatedConversion()
    worker = conv.worker()
    try:
        worker.submit("m1", 1)
        assert conv.started.wait(WAIT_S)
        worker.submit("m2", 2)  # waiting behind m1
        if how == "cancel":
            worker.cancel()
        else:
            stopper = threading.Thread(target=worker.stop)
            stopper.start()  # stop joins the thread: it returns once the gated conversion ends
        assert worker.discarded == 2  # m1 (in flight) and m2 (waiting)
        conv.gate.set()
        if how == "stop":
            stopper.join(WAIT_S)
            assert not stopper.is_alive()
            assert not worker._thread.is_alive()  # noqa: SLF001 - the thread ended
        else:
            assert _wait_idle(worker)
        assert conv.installed == []
        assert [msg for msg, _ in conv.converted] == ["m1"]  # m2 was never converted
        if how == "cancel":  # the worker goes on: a map submitted after the cancel is installed
            conv.started.clear()
            worker.submit("m3", 3)
            assert conv.wait_installed(1)
            assert conv.installed == [("converted m3", 3)]
    finally:
        conv.gate.set()
        worker.stop()


def test_cancel_waits_for_an_install_under_way() -> None:
    """Catches a cancel that returns while an install is still running (the node could then be deactivated with the
    old map landing a moment later): cancel blocks until the install ends."""
    entered, release = threading.Event(), threading.Event()
    installed: list[Any] = []

    def install(result: Any, receive_ns: int) -> None:
        entered.set()
        release.wait(WAIT_S)
        installed.append(result)

    worker = MapWorker(lambda msg, ns: msg, install, lambda ns: None)
    try:
        worker.submit("m1", 1)
        assert entered.wait(WAIT_S)
        cancelled = threading.Event()
        canceller = threading.Thread(target=lambda: (worker.cancel(), cancelled.set()))
        canceller.start()
        assert not cancelled.wait(0.2)  # still inside install: cancel has not returned (0.2 s only bounds the check)
        release.set()
        canceller.join(WAIT_S)
        assert cancelled.is_set() and installed == ["m1"]
    finally:
        release.set()
        worker.stop()


def _wait_idle(worker: MapWorker) -> bool:
    with worker._cond:  # noqa: SLF001 - the worker notifies when a conversion ends
        return worker._cond.wait_for(lambda: worker._pending is None and not worker.busy, WAIT_S)  # noqa: SLF001
