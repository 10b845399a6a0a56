"""The active predictor's input subscriptions (``tracks``, ``map``, ``tracks_poses``): tracks messages lost before the
callback are counted, and a tracker message whose transform has not arrived yet is held (at most ``TF_WAIT_S``, in
order) instead of dropped; never blocking the executor. A map goes to the node's map worker (``ros/map_worker.py``),
which converts it off the executor and installs it through :meth:`InputSubscriptions.install_map`.

Lost tracks messages: gaps in the publisher's sequence numbers (``tracks_lost_before_callback``, counted while the
topic has one publisher: the message info names no publisher) and the middleware's own ``message_lost`` events
(``tracks_lost_reported_by_rmw``: network losses, not queue overflow), where the RMW reports them.
"""

from __future__ import annotations

import threading
from typing import Any

import rclpy
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import OccupancyGrid
from rclpy.clock import Clock
from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
from visualization_msgs.msg import MarkerArray

from stgnit_ros.ros.frames import TF_WAIT_S, PendingInputs
from stgnit_ros.ros.inputs import POSES_TOPIC, track_update_from_pose_array
from stgnit_ros.ros.qos import MAP_QOS, TRACKS_QOS

#: Tracks messages that never reached the callback (queue overflow or network), from gaps in the publisher's
#: sequence numbers; counted while the topic has one publisher (the message info names no publisher).
LOST_TRACKS = "tracks_lost_before_callback"
#: Tracks messages the middleware itself reports lost (``message_lost`` event: network losses, not queue overflow).
LOST_TRACKS_RMW = "tracks_lost_reported_by_rmw"
#: Steady-time period (s) at which tracks messages held for a late transform are looked at again.
PENDING_CHECK_S = 0.01


class InputSubscriptions:
    """``node``'s input subscriptions while active (:meth:`start` at activate, :meth:`stop` at deactivate).

    ``node`` provides ``callbacks`` and ``service`` (None while not configured), ``frame_lookup``, ``map_worker``
    (None while not configured) and its clock; ``lock`` is the node's state lock, held in every callback.
    """

    def __init__(self, node: Any, lock: threading.RLock, steady: Clock) -> None:
        self._node = node
        self._lock = lock
        self._steady = steady
        #: Tracker messages held for a late transform (``waited``, ``expired``: counted over the node's life).
        self.pending = PendingInputs()
        self._pending_timer: Any = None
        self._subscriptions: list[Any] = []
        #: Whether the RMW reports lost messages (None: never activated).
        self.message_lost_supported: bool | None = None
        self._last_tracks_seq: int | None = None

    def start(self) -> None:
        node = self._node
        events = SubscriptionEventCallbacks(message_lost=self._on_tracks_lost)
        try:
            tracks = node.create_subscription(MarkerArray, "tracks", self._on_tracks, TRACKS_QOS, event_callbacks=events)
            self.message_lost_supported = True
        except UnsupportedEventTypeError:
            tracks = node.create_subscription(MarkerArray, "tracks", self._on_tracks, TRACKS_QOS)
            self.message_lost_supported = False
            node.get_logger().warning(f"{rclpy.get_rmw_implementation_identifier()} does not report lost messages: "
                                      "tracks lost before the callback are not counted")
        self._last_tracks_seq = None
        self._subscriptions = [tracks, node.create_subscription(OccupancyGrid, "map", self._on_map, MAP_QOS),
                               node.create_subscription(PoseArray, POSES_TOPIC, self._on_poses, TRACKS_QOS)]
        self._pending_timer = node.create_timer(PENDING_CHECK_S, self._release_pending, clock=self._steady)
        self._pending_timer.cancel()  # runs only while tracks wait for a transform

    def stop(self) -> None:
        """Unsubscribe; tracker messages still held are ingested as they are (their transform counted missing)."""
        if self._pending_timer is not None:
            self._node.destroy_timer(self._pending_timer)
            self._pending_timer = None
        self._ingest_held(self.pending.drain())
        for sub in self._subscriptions:
            self._node.destroy_subscription(sub)
        self._subscriptions = []

    def report(self) -> dict[str, str]:
        """The ``/diagnostics`` values of the inputs: late transforms, how lost messages are counted, the lost counts."""
        node, out = self._node, {}
        if node.frame_lookup is not None:
            misses = ", ".join(f"{k} {v}" for k, v in sorted(node.frame_lookup.misses.items())) or "none"
            out["transforms"] = (f"at each detection's stamp, no extrapolation; held for a late transform (at most "
                                 f"{TF_WAIT_S * 1e3:.0f} ms): {self.pending.waited} arrived in time, "
                                 f"{self.pending.expired} did not; misses: {misses}")
        if self.message_lost_supported is not None:
            out["lost tracks messages"] = ("counted from sequence gaps while the topic has one publisher; RMW message_lost "
                                           "events " + ("counted" if self.message_lost_supported else "not supported"))
        if node.service is not None:
            for reason in (LOST_TRACKS, LOST_TRACKS_RMW):
                out[f"dropped: {reason}"] = str(node.service.dropped.get(reason, 0))
        return out

    def _now_ns(self) -> int:
        return self._node.get_clock().now().nanoseconds

    def _on_map(self, msg: OccupancyGrid) -> None:
        worker = self._node.map_worker
        if worker is not None:
            worker.submit(msg, self._now_ns())

    def convert_map(self, msg: OccupancyGrid, receive_ns: int) -> Any:
        """On the map worker's thread: the slow half, for the configuration current now."""
        callbacks = self._node.callbacks
        return None if callbacks is None else (callbacks, callbacks.prepare_map(msg, receive_ns))

    def install_map(self, converted: Any, receive_ns: int) -> None:
        """On the map worker's thread: install under the node's lock, unless the node was cleaned up (or
        reconfigured) meanwhile."""
        if converted is None:
            return
        callbacks, prepared = converted
        with self._lock:
            if callbacks is self._node.callbacks:
                callbacks.install_map(prepared, receive_ns)

    def map_superseded(self, receive_ns: int) -> None:
        """A map still waiting for the worker was replaced by a newer one: counted (``skipped: map_superseded``)."""
        with self._lock:
            if self._node.service is not None:
                self._node.service.skipped["map_superseded"] += 1

    def _on_tracks(self, msg: MarkerArray, info: Any) -> None:
        with self._lock:
            callbacks = self._node.callbacks
            if callbacks is None:
                return
            now = self._now_ns()
            self._count_sequence_gap(info, now)
            self._ingest(callbacks.track_update(msg, now), now)

    def _on_poses(self, msg: PoseArray) -> None:
        """``tracks_poses``: a PoseArray tracker (pose index = track id, ``ros/inputs.py``)."""
        with self._lock:
            if self._node.callbacks is None:
                return
            now = self._now_ns()
            try:
                update = track_update_from_pose_array(msg)
            except Exception as exc:  # noqa: BLE001 - bad input never stops the node
                self._node.service.reject("internal_error", 1, f"tracks_poses: {exc!r}", now)
                return
            self._ingest(update, now)

    def _ingest(self, update: Any, receive_ns: int) -> None:
        """Ingest a tracker message now, or hold it while a transform at one of its stamps has not arrived yet."""
        if update is None:
            return
        self.pending.push((update, receive_ns), self._steady.now().nanoseconds)
        self._release_pending()

    def _late_transform(self, item: tuple[Any, int]) -> bool:
        update, _ = item
        lookup, callbacks = self._node.frame_lookup, self._node.callbacks
        if lookup is None or callbacks is None or not update.keys:
            return False
        target = callbacks.service.config.global_frame
        pairs = {(frame, int(stamp)) for frame, stamp in zip(update.frame_ids, update.stamps_ns) if frame != target}
        return any(lookup.late(target, frame, stamp) for frame, stamp in pairs)

    def _release_pending(self) -> None:
        with self._lock:
            self._ingest_held(self.pending.release(self._steady.now().nanoseconds, self._late_transform))
            timer = self._pending_timer
            if timer is not None:
                if len(self.pending) and timer.is_canceled():
                    timer.reset()
                elif not len(self.pending) and not timer.is_canceled():
                    timer.cancel()

    def _ingest_held(self, items: list[tuple[Any, int]]) -> None:
        callbacks = self._node.callbacks
        if callbacks is None:
            return
        for update, receive_ns in items:
            callbacks.on_track_update(update, receive_ns)

    def _count_sequence_gap(self, info: Any, now_ns: int) -> None:
        """Messages missing between two of one publisher's sequence numbers were lost before the callback."""
        seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
        topic = self._subscriptions[0].topic_name if self._subscriptions else "tracks"
        if not seq or self._node.count_publishers(topic) != 1:
            self._last_tracks_seq = None  # several publishers interleave their numbers: not countable
            return
        last, self._last_tracks_seq = self._last_tracks_seq, int(seq)
        if last is not None and seq > last + 1:
            n = int(seq - last - 1)
            self._node.service.reject(LOST_TRACKS, n, f"{n} tracks messages never reached the callback (gap in the "
                                      "publisher's sequence numbers): the node fell behind the tracker (queue depth 10) "
                                      "or the network dropped them", now_ns)

    def _on_tracks_lost(self, info: Any) -> None:
        with self._lock:
            service = self._node.service
            if service is not None:
                n = int(info.total_count_change)
                service.reject(LOST_TRACKS_RMW, n, f"the middleware reports {n} tracks messages lost "
                               f"({info.total_count} so far)", self._now_ns())
