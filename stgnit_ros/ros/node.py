"""The rclpy node ``stgnit_predictor`` (``ros2 run stgnit_ros predictor``), a managed (lifecycle) node.

A thin adapter: :class:`~stgnit_ros.ros.callbacks.PredictorCallbacks` turns
messages into calls of the ROS-free
:class:`~stgnit_ros.core.service.PredictionService` and its results into
messages; :class:`PredictorNode` wires those callbacks to topics and timers.
The bag replay drives the same callbacks in bag time.

Lifecycle (Nav2 style, ``lifecycle_msgs`` services under ``~/``): *configure*
reads and validates the parameters and loads the model (a bad ``model_path``
fails the transition with the reason logged); *activate* creates the
subscriptions and the tick timer and enables the output publishers;
*deactivate* removes them again (no output); *cleanup* frees the service;
*shutdown* tears down whatever exists. ``autostart`` (default true) configures
and activates at start, so the node runs alone; false waits for a lifecycle
manager. ``/diagnostics`` reports in every state, on a steady-clock timer (a
stopped sim clock is reported, not silent).

Topics (relative, so namespaces and remapping work): ``tracks`` (in,
MarkerArray, best effort, keep last 10: takes reliable and best-effort
trackers; 1 s of a 10 Hz tracker may wait while a tick runs; messages the RMW
loses before the callback are counted as ``tracks_lost_before_callback``),
``map`` (in, OccupancyGrid, reliable + transient_local, depth 1; converted on
a worker thread), ``predicted_paths`` (out, MarkerArray), ``predicted_points``
(out, PointCloud2), ``/diagnostics`` (out, about 1 Hz of wall time).
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

from stgnit_ros.config import STEP_S
from stgnit_ros.core.service import PredictionService
from stgnit_ros.ros.callbacks import DIAGNOSTICS_PERIOD_S, NODE_NAME, PredictorCallbacks
from stgnit_ros.ros.clock_monitor import ClockMonitor, ClockState
from stgnit_ros.ros.frames import NO_TF2, TF_WAIT_S, PendingInputs, Tf2Lookup, TransformSource, make_tf2_lookup
from stgnit_ros.ros.inputs import POSES_TOPIC, track_update_from_pose_array
from stgnit_ros.ros.map_worker import MapWorker
from stgnit_ros.ros.messages import DELETEALL, empty_cloud_message, empty_cost_message, ns_to_stamp
from stgnit_ros.ros.parameters import (
    AUTOSTART,
    BOND_HEARTBEAT_PERIOD,
    changes_of,
    declare_parameters,
    integer_to_float,
    read_config,
    unknown_overrides,
)
from stgnit_ros.ros.typed_output import TOPIC as PEOPLE_TOPIC

#: Seconds (wall) after start at which the graph is checked for another node of the same name.
DUPLICATE_CHECK_DELAY_S = 2.0
#: Tracks messages that never reached the callback (queue overflow or network), from gaps in the publisher's
#: sequence numbers; counted while the topic has one publisher (the message info names no publisher).
LOST_TRACKS = "tracks_lost_before_callback"
#: Tracks messages the middleware itself reports lost (``message_lost`` event: network losses, not queue overflow).
LOST_TRACKS_RMW = "tracks_lost_reported_by_rmw"

TRACKS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
MAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE)

_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR"}
#: Steady-time period (s) at which tracks messages held for a late transform are looked at again.
PENDING_CHECK_S = 0.01

try:  # a ROS install with bond_core has it; the PyPI wheels do not
    from bondpy.bondpy import Bond
except ImportError:  # pragma: no cover - depends on the install
    Bond = None


class StartupError(RuntimeError):
    """The node cannot start (kept for callers; a failed autostart configure no longer raises it: the node stays
    unconfigured and reports why)."""


def bond_available() -> bool:
    return Bond is not None


def _level(status: DiagnosticStatus) -> int:
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


class PredictorNode(LifecycleNode):
    """``stgnit_predictor``: tracks and map in, predicted paths and points out (a managed node)."""

    def __init__(self, *, transform_source: TransformSource | None = None, **kwargs: Any) -> None:
        """``transform_source``: where transforms come from instead of tf2 (e.g. a
        :class:`~stgnit_ros.core.tf_buffer.TfBuffer` with ``tolerance_s=0`` that the caller fills); None = tf2 where
        ``tf2_ros`` imports. Other keyword arguments go to rclpy's ``Node``."""
        super().__init__(NODE_NAME, **kwargs)
        self._transform_source = transform_source
        self._pending = PendingInputs()
        self._pending_timer = None
        self.bond = None
        self.bond_note = ""
        self._lock = threading.RLock()
        self.service: PredictionService | None = None
        self.callbacks: PredictorCallbacks | None = None
        self.configure_error: str | None = None
        self.paths_pub = self.points_pub = None
        self.costmap_pub = self.people_pub = None
        self.timer = None
        self._inputs: list[Any] = []
        self.map_worker: MapWorker | None = None
        self.frame_lookup = None
        self.message_lost_supported: bool | None = None
        self._last_tracks_seq: int | None = None
        self._tick_origin_ns: int | None = None
        self.duplicate_name = ""
        #: Done once the node is shut down (lifecycle ``shutdown``): ``main`` then exits.
        self.finalized = Future()
        self._declare_problems = declare_parameters(self)
        self.unknown_parameters = unknown_overrides(self)
        if self.unknown_parameters:
            self.get_logger().warning(f"unknown parameters ignored: {', '.join(self.unknown_parameters)}")
        for reason in self._declare_problems.values():
            self.get_logger().error(reason)
        self.add_pre_set_parameters_callback(integer_to_float)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.period_ns = round(1e9 / self.get_parameter("rate_hz").value)
        self.clock_monitor = ClockMonitor(self.period_ns)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)  # not managed: reports in every state
        self.diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics, clock=self._steady)
        self._name_timer = self.create_timer(DUPLICATE_CHECK_DELAY_S, self._check_duplicate_name, clock=self._steady)
        self._tf2_warned_at: int | None = None
        # rclpy answers nothing to a transition that is invalid in the current state (it raises in the service
        # callback): a lifecycle manager would wait forever. Answer it, with success false.
        self._service_change_state.callback = self._on_change_state
        if self.get_parameter(AUTOSTART).value:
            if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
                self.trigger_activate()
            else:  # stays unconfigured and reports why (/diagnostics ERROR); a manager or `ros2 lifecycle` may retry
                self.get_logger().error(f"autostart: configure failed, the node stays unconfigured: {self.configure_error}")

    # --- lifecycle --------------------------------------------------------------------------------------------------

    @property
    def lifecycle_state(self) -> str:
        """``unconfigured``, ``inactive``, ``active``, ``finalized`` or a transition state."""
        return str(self._state_machine.current_state[1])

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            if self._declare_problems:
                raise ValueError("; ".join(self._declare_problems.values()))
            config = read_config(self)
            service = PredictionService.from_config(config, log=self._log)
        except Exception as exc:  # noqa: BLE001 - any reason is a failed configure, logged with its reason
            self.configure_error = str(exc) or repr(exc)
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.configure_error = None
        with self._lock:
            self.service = service
            self.callbacks = PredictorCallbacks(service, self.status_name)
        self.period_ns = config.period_ns
        self.clock_monitor = ClockMonitor(self.period_ns)
        self.paths_pub = self.create_lifecycle_publisher(MarkerArray, "predicted_paths", OUTPUT_QOS)
        self.points_pub = self.create_lifecycle_publisher(PointCloud2, "predicted_points", OUTPUT_QOS)
        self.costmap_pub = self.create_lifecycle_publisher(OccupancyGrid, "predicted_costmap", MAP_QOS)
        if self.callbacks.people_types is not None:
            self.people_pub = self.create_lifecycle_publisher(self.callbacks.people_types["PredictedPeople"], PEOPLE_TOPIC, OUTPUT_QOS)
        else:
            self.get_logger().warning(self.callbacks.people_problem)
        if self._transform_source is not None:
            self.frame_lookup = Tf2Lookup(self._transform_source)
        else:
            self.frame_lookup = make_tf2_lookup(self)
        service.set_frame_lookup(self.frame_lookup)
        if self.frame_lookup is None:
            self.get_logger().warning(f"{NO_TF2} (global_frame '{config.global_frame}')")
        self.map_worker = MapWorker(self._convert_map, self._install_map, self._map_superseded)
        steps = self.period_ns / (STEP_S * 1e9)
        if abs(steps - round(steps)) > 1e-6:
            self.get_logger().info(
                f"rate_hz = {config.rate_hz}: a tick every {self.period_ns / 1e9:.3f} s is not a whole number of 0.4 s "
                "steps; each tick still predicts with the eight 0.4 s steps that end at it (successive windows overlap)")
        self.get_logger().info(f"configured: {config.resolved_model_path()} on {config.device}, {config.rate_hz} Hz")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        events = SubscriptionEventCallbacks(message_lost=self._on_tracks_lost)
        try:
            tracks = self.create_subscription(MarkerArray, "tracks", self._on_tracks, TRACKS_QOS, event_callbacks=events)
            self.message_lost_supported = True
        except UnsupportedEventTypeError:
            tracks = self.create_subscription(MarkerArray, "tracks", self._on_tracks, TRACKS_QOS)
            self.message_lost_supported = False
            self.get_logger().warning(f"{rclpy.get_rmw_implementation_identifier()} does not report lost messages: "
                                      "tracks lost before the callback are not counted")
        self._last_tracks_seq = None
        self._inputs = [tracks, self.create_subscription(OccupancyGrid, "map", self._on_map, MAP_QOS),
                        self.create_subscription(PoseArray, POSES_TOPIC, self._on_poses, TRACKS_QOS)]
        self.timer = self.create_timer(self.period_ns * 1e-9, self._on_tick)
        self._pending_timer = self.create_timer(PENDING_CHECK_S, self._release_pending, clock=self._steady)
        self._pending_timer.cancel()  # runs only while tracks wait for a transform
        self._tick_origin_ns = None
        self._create_bond()
        self.get_logger().info(f"active: subscribed to '{self.resolve_topic_name('tracks')}', "
                               f"'{self.resolve_topic_name(POSES_TOPIC)}' and '{self.resolve_topic_name('map')}', "
                               f"predicting every {self.period_ns / 1e9:.3f} s")
        return super().on_activate(state)

    def _create_bond(self) -> None:
        """Nav2's bond with the lifecycle manager (topic ``bond``, id = node name), as nav2_util forms it at activate."""
        period = float(self.get_parameter(BOND_HEARTBEAT_PERIOD).value)
        if period <= 0.0 or self.bond is not None:
            self.bond_note = "off (bond_heartbeat_period 0)" if period <= 0.0 else self.bond_note
            return
        if not bond_available():
            self.bond_note = ("not formed: bondpy is not importable (install ros-jazzy-bondpy); a Nav2 lifecycle manager "
                              "managing this node needs bond_timeout: 0.0")
            self.get_logger().warning(f"bond {self.bond_note}")
            return
        self.bond = Bond("bond", self.get_name(), self, on_broken=self._bond_broken, on_formed=self._bond_formed)
        self.bond.heartbeat_period = period
        self.bond.heartbeat_timeout = 4.0
        self.bond.start()
        self.bond_note = f"started (heartbeat every {period:g} s), waiting for the lifecycle manager"

    def _bond_formed(self) -> None:
        self.bond_note = "formed with the lifecycle manager"

    def _bond_broken(self) -> None:
        self.bond_note = ("broken or never formed: no lifecycle manager on this bond (one with bond_timeout 0.0 forms "
                          "none), or it stopped")

    def _destroy_bond(self) -> None:
        if self.bond is not None:
            self.bond.shutdown()
            self.bond = None
            self.bond_note = "broken (not active)"

    def _on_change_state(self, request: Any, response: Any) -> Any:
        """``~/change_state``: rclpy's handler, but an invalid transition gets ``success: false`` instead of no answer."""
        transition = request.transition
        valid = {t[0]: t[1] for t in self._state_machine.available_transitions}
        tid = transition.id
        if transition.label:
            tid = next((i for i, label in valid.items() if label == transition.label), None)
        if tid not in valid:
            self.get_logger().warning(
                f"transition {transition.label or transition.id} refused: not valid in state '{self.lifecycle_state}' "
                f"(valid: {', '.join(sorted(valid.values())) or 'none'})"
                + ("; this node starts itself (autostart true): a lifecycle manager that manages it needs autostart "
                   "false" if self.get_parameter(AUTOSTART).value and tid == 1 else ""))
            response.success = False
            return response
        try:
            response.success = self.trigger_transition(tid) == TransitionCallbackReturn.SUCCESS
        except Exception as exc:  # noqa: BLE001 - answer the manager whatever rclpy raised
            self.get_logger().error(f"transition {tid} failed: {exc!r}")
            response.success = False
        return response

    def trigger_transition(self, transition_id: int) -> TransitionCallbackReturn:
        """Run the transition ``transition_id`` (a ``lifecycle_msgs/Transition`` id) as the change_state service does."""
        triggers = {1: self.trigger_configure, 2: self.trigger_cleanup, 3: self.trigger_activate,
                    4: self.trigger_deactivate, 5: self.trigger_shutdown, 6: self.trigger_shutdown, 7: self.trigger_shutdown}
        return triggers[transition_id]()

    @property
    def status_name(self) -> str:
        """The node's name in ``/diagnostics``: with its namespace (``robot1/stgnit_predictor``), so robots differ."""
        return self.get_fully_qualified_name().lstrip("/")

    def _stop_activity(self) -> None:
        self._destroy_bond()
        if self.timer is not None:
            self.destroy_timer(self.timer)
            self.timer = None
        if self._pending_timer is not None:
            self.destroy_timer(self._pending_timer)
            self._pending_timer = None
        self._ingest_held(self._pending.drain())
        for sub in self._inputs:
            self.destroy_subscription(sub)
        self._inputs = []

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_activity()
        self._publish_nobody()
        if self.map_worker is not None:
            self.map_worker.cancel()  # a map converting now is not installed while inactive (re-received on activate)
        self.get_logger().info("inactive: not predicting")
        return super().on_deactivate(state)

    def _free(self) -> None:
        if self.timer is not None:  # still active (shutdown or destroy from active): leave no prediction behind
            self._stop_activity()
            self._publish_nobody()
        self._stop_activity()
        if self.map_worker is not None:
            self.map_worker.stop()
            self.map_worker = None
        for pub in (self.paths_pub, self.points_pub, self.costmap_pub, self.people_pub):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        self.paths_pub = self.points_pub = None
        self.costmap_pub = self.people_pub = None
        if self.frame_lookup is not None:
            self.frame_lookup.close()
            self.frame_lookup = None
        with self._lock:
            self.service = None
            self.callbacks = None

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._free()
        self.get_logger().info("cleaned up: model and tracks freed")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._free()
        self.get_logger().info("shut down (lifecycle): exiting")
        self.finalized.set_result(True)
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error(f"error in a transition from {state.label}: freeing everything (back to unconfigured)")
        self._free()
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        self._free()
        super().destroy_node()
        # rclpy 7.1: the lifecycle state machine holds the node handle, so without this the node stays in the graph
        # (and its rosout publisher registered) until the process exits
        self._state_machine.destroy_when_not_in_use()

    # --- parameters ---------------------------------------------------------------------------------------------------

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Tunables go to ``PredictionService.reconfigure``; rejected with its reason. Read-only ones never get here."""
        for p in params:
            if p.name == "use_sim_time" and self.lifecycle_state == "active":
                return SetParametersResult(successful=False, reason=(
                    "use_sim_time cannot change while active (the tick timer and the track histories run on the clock): "
                    "deactivate, set it, activate"))
        changes = changes_of(params)
        if not changes:
            return SetParametersResult(successful=True)
        with self._lock:
            try:
                if self.service is None:  # not configured: checked now, used at the next configure
                    read_config(self, changes)
                else:
                    self.service.reconfigure(changes)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        self.get_logger().info(f"parameters changed: {changes}")
        return SetParametersResult(successful=True)

    # --- callbacks ------------------------------------------------------------------------------------------------------

    def _log(self, level: int, text: str) -> None:
        logger = self.get_logger()
        if level >= logging.ERROR:
            logger.error(text)
        elif level >= logging.WARNING:
            logger.warning(text)
        else:
            logger.info(text)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_tracks(self, msg: MarkerArray, info: Any) -> None:
        with self._lock:
            if self.callbacks is None:
                return
            now = self._now_ns()
            self._count_sequence_gap(info, now)
            self._ingest(self.callbacks.track_update(msg, now), now)

    def _on_poses(self, msg: PoseArray) -> None:
        """``tracks_poses``: a PoseArray tracker (pose index = track id, ``ros/inputs.py``)."""
        with self._lock:
            if self.callbacks is None:
                return
            now = self._now_ns()
            try:
                update = track_update_from_pose_array(msg)
            except Exception as exc:  # noqa: BLE001 - bad input never stops the node
                self.service.reject("internal_error", 1, f"tracks_poses: {exc!r}", now)
                return
            self._ingest(update, now)

    # --- transforms that arrive after the detections ------------------------------------------------------------------

    def _ingest(self, update: Any, receive_ns: int) -> None:
        """Ingest a tracker message now, or hold it (at most ``TF_WAIT_S``, in order) while a transform at one of its
        stamps has not arrived yet; never blocks the executor."""
        if update is None:
            return
        self._pending.push((update, receive_ns), self._steady.now().nanoseconds)
        self._release_pending()

    def _late_transform(self, item: tuple[Any, int]) -> bool:
        update, _ = item
        lookup, callbacks = self.frame_lookup, self.callbacks
        if lookup is None or callbacks is None or not update.keys:
            return False
        target = callbacks.service.config.global_frame
        pairs = {(frame, int(stamp)) for frame, stamp in zip(update.frame_ids, update.stamps_ns) if frame != target}
        return any(lookup.late(target, frame, stamp) for frame, stamp in pairs)

    def _release_pending(self) -> None:
        with self._lock:
            self._ingest_held(self._pending.release(self._steady.now().nanoseconds, self._late_transform))
            timer = self._pending_timer
            if timer is not None:
                if len(self._pending) and timer.is_canceled():
                    timer.reset()
                elif not len(self._pending) and not timer.is_canceled():
                    timer.cancel()

    def _ingest_held(self, items: list[tuple[Any, int]]) -> None:
        callbacks = self.callbacks
        if callbacks is None:
            return
        for update, receive_ns in items:
            callbacks.on_track_update(update, receive_ns)

    def _count_sequence_gap(self, info: Any, now_ns: int) -> None:
        """Messages missing between two of one publisher's sequence numbers were lost before the callback."""
        seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
        if not seq or self.count_publishers(self._inputs[0].topic_name if self._inputs else "tracks") != 1:
            self._last_tracks_seq = None  # several publishers interleave their numbers: not countable
            return
        last, self._last_tracks_seq = self._last_tracks_seq, int(seq)
        if last is not None and seq > last + 1:
            n = int(seq - last - 1)
            self.service.reject(LOST_TRACKS, n, f"{n} tracks messages never reached the callback (gap in the publisher's "
                                "sequence numbers): the node fell behind the tracker (queue depth 10) or the network dropped them",
                                now_ns)

    def _on_tracks_lost(self, info: Any) -> None:
        with self._lock:
            if self.service is not None:
                n = int(info.total_count_change)
                self.service.reject(LOST_TRACKS_RMW, n, f"the middleware reports {n} tracks messages lost "
                                    f"({info.total_count} so far)", self._now_ns())

    def _on_map(self, msg: OccupancyGrid) -> None:
        if self.map_worker is not None:
            self.map_worker.submit(msg, self._now_ns())

    def _convert_map(self, msg: OccupancyGrid, receive_ns: int) -> Any:
        callbacks = self.callbacks
        return None if callbacks is None else (callbacks, callbacks.prepare_map(msg, receive_ns))

    def _install_map(self, converted: Any, receive_ns: int) -> None:
        if converted is None:
            return
        callbacks, prepared = converted
        with self._lock:
            if callbacks is self.callbacks:  # not cleaned up (or reconfigured) meanwhile
                callbacks.install_map(prepared, receive_ns)

    def _map_superseded(self, receive_ns: int) -> None:
        with self._lock:
            if self.service is not None:
                self.service.skipped["map_superseded"] += 1

    def _scheduled_tick_ns(self) -> int:
        """The time this tick was due, on the timer's exact grid (a late tick keeps its due time, skipped ones are gaps).

        Estimated as the next call time minus one period (two clock reads, so off by microseconds), then snapped to
        the grid of the first tick; a clock jump (sim time looping) starts a new grid.
        """
        now = self._now_ns()
        until = self.timer.time_until_next_call() if self.timer is not None else None
        estimate = now if until is None or not (0 <= until <= self.period_ns) else now + until - self.period_ns
        origin = self._tick_origin_ns
        if origin is not None:
            snapped = origin + round((estimate - origin) / self.period_ns) * self.period_ns
            if abs(snapped - estimate) <= self.period_ns // 8:
                return snapped
        self._tick_origin_ns = estimate
        return estimate

    def _publish(self, publisher: Any, msg: Any) -> None:
        """Publish, unless the context is shutting down (SIGINT can land inside a timer callback)."""
        if publisher is None:
            return
        try:
            publisher.publish(msg)
        except Exception:
            if self.context.ok():
                raise

    def _on_tick(self) -> None:
        with self._lock:
            if self.callbacks is None:
                return
            callbacks = self.callbacks
            callbacks.build_costmap = self.costmap_pub is not None and self.costmap_pub.get_subscription_count() > 0
            callbacks.build_people = self.people_pub is not None and self.people_pub.get_subscription_count() > 0
            out = callbacks.on_tick(self._scheduled_tick_ns())
        if out is not None:
            _, paths, points = out
            self._publish(self.paths_pub, paths)
            self._publish(self.points_pub, points)
            if callbacks.costmap is not None:
                self._publish(self.costmap_pub, callbacks.costmap)
            if callbacks.people is not None:
                self._publish(self.people_pub, callbacks.people)

    def _publish_nobody(self) -> None:
        """Before the outputs go inactive: an empty cloud, a free cost grid and a DELETEALL of the markers, so a
        costmap or RViz holds no prediction of a node that stopped predicting."""
        callbacks = self.callbacks
        if callbacks is None:
            return
        frame, now = callbacks.service.config.global_frame, self._now_ns()
        self._publish(self.points_pub, empty_cloud_message(frame, now))
        self._publish(self.costmap_pub, empty_cost_message(now, frame, callbacks.costmap))
        self._publish(self.paths_pub, MarkerArray(markers=[Marker(header=Header(frame_id=frame, stamp=ns_to_stamp(now)),
                                                                  action=DELETEALL)]))

    # --- monitoring -----------------------------------------------------------------------------------------------------

    def _check_duplicate_name(self) -> None:
        """One-shot: another node with this name and namespace in the graph is warned about (and in /diagnostics)."""
        self.destroy_timer(self._name_timer)
        me = (self.get_name(), self.get_namespace())
        same = sum(1 for name, ns in self.get_node_names_and_namespaces() if (name, ns) == me)
        if same > 1:
            full = self.get_fully_qualified_name()
            self.duplicate_name = (f"{same} nodes named {full} in the graph: their parameters, lifecycle services and "
                                   "outputs mix; give each its own name or namespace")
            self.get_logger().warning(self.duplicate_name)

    def clock_state(self) -> ClockState:
        return self.clock_monitor.poll(bool(self.get_parameter("use_sim_time").value), self._now_ns(),
                                       self._steady.now().nanoseconds)

    def _warn_no_tf2(self, status: DiagnosticStatus, now_ns: int) -> None:
        """Without tf2, observations in other frames are dropped by the service; say why, throttled."""
        counts = {kv.key: kv.value for kv in status.values}
        frames = sum(int(v) for k, v in counts.items() if k.startswith("dropped: ") and "frame" in k and v.isdigit())
        steady = self._steady.now().nanoseconds
        if frames and (self._tf2_warned_at is None or steady - self._tf2_warned_at > 10e9):
            self._tf2_warned_at = steady
            self.get_logger().warning(f"{frames} observations or maps not in global_frame dropped so far: {NO_TF2}")

    def diagnostics(self) -> DiagnosticArray:
        """``/diagnostics``: the service's report (if configured) plus lifecycle, clock and start-up problems."""
        with self._lock:
            now = self._now_ns()
            clock = self.clock_state()
            state = self.lifecycle_state
            if self.callbacks is not None:
                msg = self.callbacks.on_diagnostics(now)
                status = msg.status[0]
            else:
                status = DiagnosticStatus(name=f"{self.status_name}: prediction", hardware_id=self.status_name,
                                          level=DiagnosticStatus.OK, message=f"{state}: not predicting")
                msg = DiagnosticArray(header=Header(stamp=ns_to_stamp(now)), status=[status])
        problems: list[tuple[int, str]] = []
        if self.configure_error:
            problems.append((2, f"configure failed: {self.configure_error}"))
        if state == "active" and clock.level:
            problems.append((clock.level, clock.text))
        if self.duplicate_name:
            problems.append((1, self.duplicate_name))
        if self.unknown_parameters:
            problems.append((1, f"unknown parameters ignored: {', '.join(self.unknown_parameters)}"))
        if state == "inactive":
            problems.append((0, "inactive (lifecycle): not predicting"))
        if self.frame_lookup is None and state in ("inactive", "active"):
            problems.append((1, NO_TF2))
        source = "tf2" if self._transform_source is None else type(self._transform_source).__name__
        extra = {"lifecycle state": state, "clock": f"{_LEVELS[clock.level]}: {clock.text}",
                 "frames": source if self.frame_lookup is not None else NO_TF2}
        if self.callbacks is not None:
            extra["typed output"] = PEOPLE_TOPIC if self.callbacks.people_types is not None else self.callbacks.people_problem
        if self.frame_lookup is not None:
            misses = ", ".join(f"{k} {v}" for k, v in sorted(self.frame_lookup.misses.items())) or "none"
            extra["transforms"] = (f"at each detection's stamp, no extrapolation; held for a late transform (at most "
                                   f"{TF_WAIT_S * 1e3:.0f} ms): {self._pending.waited} arrived in time, "
                                   f"{self._pending.expired} did not; misses: {misses}")
        if self.bond_note:
            extra["bond"] = self.bond_note
        if self.map_worker is not None:
            extra["map conversion"] = "idle" if self.map_worker.idle() else "in progress (worker thread)"
        if self.message_lost_supported is not None:
            extra["lost tracks messages"] = ("counted from sequence gaps while the topic has one publisher; RMW message_lost "
                                             "events " + ("counted" if self.message_lost_supported else "not supported"))
        if self.service is not None:
            for reason in (LOST_TRACKS, LOST_TRACKS_RMW):
                extra.setdefault(f"dropped: {reason}", str(self.service.dropped.get(reason, 0)))
        if self.frame_lookup is None:
            self._warn_no_tf2(status, now)
        have = {kv.key for kv in status.values}
        status.values.extend(KeyValue(key=k, value=str(v)) for k, v in extra.items() if k not in have)
        if problems:
            level = max([_level(status)] + [lv for lv, _ in problems])
            texts = [text for lv, text in problems if lv > 0 or state != "active"]
            if _level(status) > 0:
                texts.append(status.message)
            status.level = bytes([level])
            status.message = "; ".join(texts) if texts else status.message
        return msg

    def _on_diagnostics(self) -> None:
        self._publish(self.diagnostics_pub, self.diagnostics())

    def count_executor_error(self, exc: BaseException) -> None:
        """An error rclpy raised out of the executor, outside the node's callbacks: counted as a dropped input
        (``executor_error``) once configured, logged (throttled) in any state."""
        detail = f"the executor raised {exc!r}: that input is lost, the node goes on"
        with self._lock:
            service = self.service
            if service is not None:
                service.reject("executor_error", 1, detail, self._now_ns())
                return
        self.get_logger().error(detail, throttle_duration_sec=5.0)


#: Seconds the process keeps spinning after the lifecycle shutdown transition, so that DDS
#: delivers the transition's answer to the manager before the node leaves the graph (under
#: load, tearing down at once lost it: the manager waited in vain).
SHUTDOWN_LINGER_S = 1.0


def _linger(node: PredictorNode, seconds: float) -> None:
    """Keep spinning ``seconds`` after the lifecycle shutdown (only a grace period: it ends early, quietly, when the
    context goes down or the executor raises)."""
    end = time.monotonic() + seconds
    while rclpy.ok() and time.monotonic() < end:
        try:
            rclpy.spin_once(node, timeout_sec=0.05)
        except Exception:  # noqa: BLE001 - the node is finished; nothing is lost by leaving now
            return


def spin_until_finalized(node: PredictorNode) -> None:
    """Spin ``node`` until its lifecycle shutdown (``node.finalized``) or until the context is shut down (SIGINT).

    The node's own callbacks guard themselves; an error rclpy raises out of the executor beside them
    (e.g. taking a message fails) does not end the node: while the context runs it is counted
    (``executor_error``, in ``/diagnostics``) and logged, throttled, and spinning goes on. Once SIGINT
    has shut the context down, such an error (a take racing the shutdown) ends the spin quietly.
    """
    while rclpy.ok() and not node.finalized.done():
        try:
            rclpy.spin_until_future_complete(node, node.finalized)
        except ExternalShutdownException:  # an Exception too: the shutdown itself, for main (KeyboardInterrupt is not caught here)
            raise
        except Exception as exc:  # noqa: BLE001 - the node must keep running
            if not rclpy.ok():
                return
            node.count_executor_error(exc)


def _close(node: PredictorNode | None) -> None:
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``predictor``: spin until SIGINT (a second one while closing is ignored) or the lifecycle
    shutdown transition; 0 then, 1 if it cannot start."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        try:
            node = PredictorNode()
            spin_until_finalized(node)  # until SIGINT or the lifecycle shutdown
            if node.finalized.done():
                _linger(node, SHUTDOWN_LINGER_S)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except StartupError as exc:
            rclpy.logging.get_logger(NODE_NAME).fatal(f"cannot start: {exc}")
            code = 1
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # closing takes well under a second; a second Ctrl-C must not break it
        _close(node)
    except KeyboardInterrupt:  # the second SIGINT landed before it was ignored
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        _close(node)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
