"""Transforms for the node: a ``FrameLookup`` over a transform source, and the short wait for late transforms.

:class:`Tf2Lookup` answers ``(target_frame, source_frame, stamp_ns)`` at the
detection's own stamp, from a *transform source* (:class:`TransformSource`):

- ``tf2_ros.Buffer`` (a ROS install: :class:`Tf2RosSource`, fed by a
  ``TransformListener`` on ``/tf`` and ``/tf_static``); the buffer is created
  with the node, so a sim-time clock that jumps back (a looping bag) clears it;
- :class:`~stgnit_ros.core.tf_buffer.TfBuffer` with ``tolerance_s=0`` (plain
  Python; whoever owns it fills it: a test, an application). The node cannot
  fill one from ``/tf`` itself: that needs ``tf2_msgs``, which has no PyPI wheel.

There is no extrapolation: a stamp newer than the newest transform is a miss,
not "the latest one". The node holds such a tracks message for at most
``TF_WAIT_S`` (:class:`PendingInputs`, without blocking the executor) and
ingests it once the transform at its stamp has arrived, or after the wait, when
the service drops and counts what still has no transform (``no_transform``).

``tf2_ros`` is imported optionally (the PyPI ROS wheels have none, a ROS install
has it from ``tf2_ros_py``): where it is missing and no source is given,
:func:`make_tf2_lookup` returns None and the service accepts only observations
and maps already in ``global_frame``; the node says so loudly (a warning at
configure, WARN in ``/diagnostics``).
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Callable
from typing import Any, Protocol

try:  # a ROS install has it (tf2_ros_py); the venv does not
    import tf2_ros
except ImportError:  # pragma: no cover - depends on the install
    tf2_ros = None

from rclpy.node import Node
from rclpy.time import Time

from stgnit_ros.core.tf_buffer import TfLookup
from stgnit_ros.core.transforms import Transform2D

#: Longest a tracks message waits (steady time, s) for the transform at its stamp before it is ingested anyway.
TF_WAIT_S = 0.05
#: Tracks messages held at most while waiting; beyond it the oldest is ingested at once.
MAX_HELD = 20
#: Why frames other than global_frame are refused here, for the log and /diagnostics.
NO_TF2 = ("tf2_ros is not importable (install ros-jazzy-tf2-ros-py; the PyPI ROS wheels have none): only observations "
          "and maps in global_frame are used, every other frame is dropped")
#: A miss whose transform may still come (the stamp is newer than the newest transform): worth waiting for.
LATE = "after_last"


class TransformSource(Protocol):
    """Where :class:`Tf2Lookup` reads transforms: ``lookup(target, source, stamp_ns) -> TfLookup`` at the stamp
    (interpolated between two transforms; ``stamp_ns`` 0 = the latest), never extrapolated: a stamp newer than the
    newest transform misses with reason :data:`LATE`."""

    def lookup(self, target_frame: str, source_frame: str, stamp_ns: int) -> TfLookup: ...


class Tf2RosSource:
    """A ``tf2_ros.Buffer`` as a :class:`TransformSource`."""

    def __init__(self, buffer: Any) -> None:
        self.buffer = buffer

    def lookup(self, target_frame: str, source_frame: str, stamp_ns: int) -> TfLookup:
        when = Time(nanoseconds=int(stamp_ns))
        try:
            if self.buffer.can_transform(target_frame, source_frame, when):
                stamped = self.buffer.lookup_transform(target_frame, source_frame, when)
                t, q = stamped.transform.translation, stamped.transform.rotation
                return TfLookup(Transform2D.from_translation_quaternion(target_frame, source_frame, t.x, t.y, t.z,
                                                                        q.x, q.y, q.z, q.w))
            if stamp_ns == 0 or not self.buffer.can_transform(target_frame, source_frame, Time()):
                return TfLookup(None, "unknown_frame")
            latest = self.buffer.lookup_transform(target_frame, source_frame, Time()).header.stamp
            latest_ns = latest.sec * 1_000_000_000 + latest.nanosec
            return TfLookup(None, LATE if stamp_ns > latest_ns else "before_first")
        except (tf2_ros.TransformException, ValueError) as exc:
            return TfLookup(None, type(exc).__name__)


class Tf2Lookup:
    """A :data:`~stgnit_ros.core.transforms.FrameLookup` over a :class:`TransformSource`:
    ``(target_frame, source_frame, stamp_ns) -> Transform2D | None``; misses counted by reason in :attr:`misses`.

    ``on_close`` (if given) releases what the source holds on a node (tf2's listener, service and clock callback);
    :meth:`close` calls it once.
    """

    def __init__(self, source: TransformSource, on_close: Callable[[], None] | None = None) -> None:
        self.source = source
        self._on_close = on_close
        self.misses: Counter = Counter()

    def __call__(self, target_frame: str, source_frame: str, stamp_ns: int) -> Transform2D | None:
        found = self.source.lookup(target_frame, source_frame, int(stamp_ns))
        if found.transform is None:
            self.misses[found.reason or "no_transform"] += 1
        return found.transform

    def late(self, target_frame: str, source_frame: str, stamp_ns: int) -> bool:
        """True if the transform at ``stamp_ns`` is not there yet but may come (newer than the newest one)."""
        if stamp_ns == 0:
            return False
        found = self.source.lookup(target_frame, source_frame, int(stamp_ns))
        return found.transform is None and found.reason == LATE

    def close(self) -> None:
        if self._on_close is not None:
            self._on_close()
            self._on_close = None


def tf2_available() -> bool:
    return tf2_ros is not None


def make_tf2_lookup(node: Node) -> Tf2Lookup | None:
    """A tf2 lookup on ``node`` (a ``tf2_ros.Buffer`` created with the node, so a clock jump back clears it, and a
    listener on ``/tf``, ``/tf_static``), or None without tf2_ros."""
    if not tf2_available():
        return None
    buffer = tf2_ros.Buffer(node=node)  # on the node's clock: a jump back in sim time clears it
    listener = tf2_ros.TransformListener(buffer, node, spin_thread=False)

    def release() -> None:  # cleanup then configure again must not leave a second tf2_frames service or jump callback
        listener.unregister()
        service = getattr(buffer, "srv", None)
        if service is not None:
            node.destroy_service(service)
        handle = getattr(buffer, "jump_handle", None)
        if handle is not None:
            handle.unregister()

    return Tf2Lookup(Tf2RosSource(buffer), release)


class PendingInputs:
    """Inputs held (first in, first out) until the transforms at their stamps arrive, for at most ``wait_ns``.

    :meth:`push` adds one; :meth:`release` returns those to ingest now, in arrival order: from the oldest on, every
    item that no longer waits for a transform (``waiting(item)`` False), that has waited ``wait_ns``, or that
    overflows ``max_held``. Nothing is blocked and nothing is lost: an item past its wait is released too (its
    missing transforms are then counted where it is ingested). Counts: ``waited`` (released after its transform
    arrived), ``expired`` (released at the end of its wait or by overflow, still waiting).
    """

    def __init__(self, wait_s: float = TF_WAIT_S, max_held: int = MAX_HELD) -> None:
        self.wait_ns = round(wait_s * 1e9)
        self.max_held = max_held
        self._held: deque[tuple[Any, int, bool]] = deque()  # (item, since_ns, has waited)
        self.waited = 0
        self.expired = 0

    def __len__(self) -> int:
        return len(self._held)

    def push(self, item: Any, now_ns: int) -> None:
        self._held.append((item, int(now_ns), False))

    def release(self, now_ns: int, waiting: Callable[[Any], bool]) -> list[Any]:
        out = []
        while self._held:
            item, since, held_before = self._held[0]
            late = waiting(item)
            if late and now_ns - since < self.wait_ns and len(self._held) <= self.max_held:
                self._held[0] = (item, since, True)
                break
            self._held.popleft()
            if late:
                self.expired += 1
            elif held_before:
                self.waited += 1
            out.append(item)
        return out

    def drain(self) -> list[Any]:
        """Everything held, in order (deactivate: ingested now, missing transforms counted)."""
        out = [item for item, _, _ in self._held]
        self._held.clear()
        return out
