"""The rclpy node ``stgnit_predictor`` (``ros2 run stgnit_ros predictor``), a managed (lifecycle) node.

A thin adapter: :class:`~stgnit_ros.ros.callbacks.PredictorCallbacks` turns
messages into calls of the ROS-free
:class:`~stgnit_ros.core.service.PredictionService` and its results into
messages; :class:`PredictorNode` wires those callbacks to topics and timers.
The bag replay drives the same callbacks in bag time.
The node's parts, one module each: ``input_subscriptions`` (the inputs), ``publishers``
(the outputs), ``bond`` (Nav2's bond), ``transitions`` (invalid transitions answered),
``diagnostics`` (the report), ``tick_grid`` (tick due times), ``spin`` (what ``main`` runs).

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
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.task import Future

from stgnit_ros.config import STEP_S
from stgnit_ros.core.service import PredictionService
from stgnit_ros.ros.bond import ManagerBond
from stgnit_ros.ros.callbacks import DIAGNOSTICS_PERIOD_S, NODE_NAME, PredictorCallbacks
from stgnit_ros.ros.clock_monitor import ClockMonitor, ClockState
from stgnit_ros.ros.diagnostics import LEVEL_NAMES, frames_dropped, merge_node_state, node_problems, not_predicting_message
from stgnit_ros.ros.frames import NO_TF2, Tf2Lookup, TransformSource, make_tf2_lookup
from stgnit_ros.ros.input_subscriptions import InputSubscriptions
from stgnit_ros.ros.inputs import POSES_TOPIC
from stgnit_ros.ros.map_worker import MapWorker
from stgnit_ros.ros.parameters import (
    AUTOSTART,
    BOND_HEARTBEAT_PERIOD,
    changes_of,
    declare_parameters,
    integer_to_float,
    read_config,
    unknown_overrides,
)
from stgnit_ros.ros.publishers import OutputPublishers, publish
from stgnit_ros.ros.spin import SHUTDOWN_LINGER_S, close, linger, spin_until_finalized
from stgnit_ros.ros.tick_grid import TickGrid
from stgnit_ros.ros.transitions import guard_change_state
from stgnit_ros.ros.typed_output import TOPIC as PEOPLE_TOPIC

#: Seconds (wall) after start at which the graph is checked for another node of the same name.
DUPLICATE_CHECK_DELAY_S = 2.0
#: Maps whose conversion was waiting or in progress at deactivate, not installed (the latched map comes anew on
#: activate); shown as ``skipped: map_discarded_at_deactivate``.
MAP_DISCARDED = "map_discarded_at_deactivate"


class StartupError(RuntimeError):
    """The node cannot start (for callers; a failed autostart configure does not raise it: the node stays
    unconfigured and reports why)."""


class PredictorNode(LifecycleNode):
    """``stgnit_predictor``: tracks and map in, predicted paths and points out (a managed node)."""

    def __init__(self, *, transform_source: TransformSource | None = None, **kwargs: Any) -> None:
        """``transform_source``: where transforms come from instead of tf2 (e.g. a
        :class:`~stgnit_ros.core.tf_buffer.TfBuffer` with ``tolerance_s=0`` that the caller fills); None = tf2 where
        ``tf2_ros`` imports. Other keyword arguments go to rclpy's ``Node``."""
        super().__init__(NODE_NAME, **kwargs)
        self._transform_source = transform_source
        self.manager_bond = ManagerBond(self)
        self._lock = threading.RLock()
        self.service: PredictionService | None = None
        self.callbacks: PredictorCallbacks | None = None
        self.configure_error: str | None = None
        self.outputs: OutputPublishers | None = None
        self.timer = None
        self.map_worker: MapWorker | None = None
        self.frame_lookup = None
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
        self.tick_grid = TickGrid(self.period_ns)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.inputs = InputSubscriptions(self, self._lock, self._steady)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)  # not managed: reports in every state
        self.diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics, clock=self._steady)
        self._name_timer = self.create_timer(DUPLICATE_CHECK_DELAY_S, self._check_duplicate_name, clock=self._steady)
        self._tf2_warned_at: int | None = None
        guard_change_state(self, lambda: bool(self.get_parameter(AUTOSTART).value))  # invalid transitions answered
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
        self.tick_grid = TickGrid(self.period_ns)
        types = self.callbacks.people_types
        self.outputs = OutputPublishers(self, types["PredictedPeople"] if types is not None else None)
        if types is None:
            self.get_logger().warning(self.callbacks.people_problem)
        if self._transform_source is not None:
            self.frame_lookup = Tf2Lookup(self._transform_source)
        else:
            self.frame_lookup = make_tf2_lookup(self)
        service.set_frame_lookup(self.frame_lookup)
        if self.frame_lookup is None:
            self.get_logger().warning(f"{NO_TF2} (global_frame '{config.global_frame}')")
        self.map_worker = MapWorker(self.inputs.convert_map, self.inputs.install_map, self.inputs.map_superseded)
        steps = self.period_ns / (STEP_S * 1e9)
        if abs(steps - round(steps)) > 1e-6:
            self.get_logger().info(
                f"rate_hz = {config.rate_hz}: a tick every {self.period_ns / 1e9:.3f} s is not a whole number of 0.4 s "
                "steps; each tick still predicts with the eight 0.4 s steps that end at it (successive windows overlap)")
        self.get_logger().info(f"configured: {config.resolved_model_path()} on {config.device}, {config.rate_hz} Hz")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.inputs.start()
        self.timer = self.create_timer(self.period_ns * 1e-9, self._on_tick)
        self.tick_grid.reset()
        self.manager_bond.start(float(self.get_parameter(BOND_HEARTBEAT_PERIOD).value))
        self.get_logger().info(f"active: subscribed to '{self.resolve_topic_name('tracks')}', "
                               f"'{self.resolve_topic_name(POSES_TOPIC)}' and '{self.resolve_topic_name('map')}', "
                               f"predicting every {self.period_ns / 1e9:.3f} s")
        return super().on_activate(state)

    @property
    def status_name(self) -> str:
        """The node's name in ``/diagnostics``: with its namespace (``robot1/stgnit_predictor``), so robots differ."""
        return self.get_fully_qualified_name().lstrip("/")

    def _stop_activity(self) -> None:
        self.manager_bond.stop()
        if self.timer is not None:
            self.destroy_timer(self.timer)
            self.timer = None
        self.inputs.stop()

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_activity()
        self._publish_nobody()
        discarded = ""
        if self.map_worker is not None:
            before = self.map_worker.discarded
            self.map_worker.cancel()  # a map converting now is not installed while inactive (re-received on activate)
            if self.map_worker.discarded > before:
                discarded = f" (a map not yet installed discarded: {MAP_DISCARDED}; received again on activate)"
        self.get_logger().info(f"inactive: not predicting{discarded}")
        return super().on_deactivate(state)

    def _free(self) -> None:
        if self.timer is not None:  # still active (shutdown or destroy from active): leave no prediction behind
            self._stop_activity()
            self._publish_nobody()
        self._stop_activity()
        if self.map_worker is not None:
            self.map_worker.stop()
            self.map_worker = None
        if self.outputs is not None:
            self.outputs.destroy()
            self.outputs = None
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

    def _on_tick(self) -> None:
        with self._lock:
            if self.callbacks is None:
                return
            callbacks, outputs = self.callbacks, self.outputs
            callbacks.build_costmap = outputs is not None and outputs.costmap_wanted()
            callbacks.build_people = outputs is not None and outputs.people_wanted()
            until = self.timer.time_until_next_call() if self.timer is not None else None
            out = callbacks.on_tick(self.tick_grid.due_ns(self._now_ns(), until))
        if out is not None and outputs is not None:
            _, paths, points = out
            outputs.publish_tick(paths, points, callbacks.costmap, callbacks.people)

    def _publish_nobody(self) -> None:
        """Before the outputs go inactive: no prediction left behind (:meth:`OutputPublishers.publish_nobody`)."""
        if self.callbacks is not None and self.outputs is not None:
            self.outputs.publish_nobody(self.callbacks.service.config.global_frame, self._now_ns(), self.callbacks.costmap)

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
        frames = frames_dropped(status)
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
            msg = self.callbacks.on_diagnostics(now) if self.callbacks is not None else not_predicting_message(
                self.status_name, state, now)
            status = msg.status[0]
        problems = node_problems(state, (clock.level, clock.text), self.configure_error, self.duplicate_name,
                                 self.unknown_parameters, NO_TF2 if self.frame_lookup is None else "")
        source = "tf2" if self._transform_source is None else type(self._transform_source).__name__
        extra = {"lifecycle state": state, "clock": f"{LEVEL_NAMES[clock.level]}: {clock.text}",
                 "frames": source if self.frame_lookup is not None else NO_TF2}
        if self.callbacks is not None:
            extra["typed output"] = PEOPLE_TOPIC if self.callbacks.people_types is not None else self.callbacks.people_problem
        extra.update(self.inputs.report())
        if self.manager_bond.note:
            extra["bond"] = self.manager_bond.note
        if self.map_worker is not None:
            extra["map conversion"] = "idle" if self.map_worker.idle() else "in progress (worker thread)"
            extra[f"skipped: {MAP_DISCARDED}"] = str(self.map_worker.discarded)
        if self.frame_lookup is None:
            self._warn_no_tf2(status, now)
        return merge_node_state(msg, problems, extra, state)

    def _on_diagnostics(self) -> None:
        publish(self, self.diagnostics_pub, self.diagnostics())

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
                linger(node, SHUTDOWN_LINGER_S)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except StartupError as exc:
            rclpy.logging.get_logger(NODE_NAME).fatal(f"cannot start: {exc}")
            code = 1
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # closing takes well under a second; a second Ctrl-C must not break it
        close(node)
    except KeyboardInterrupt:  # the second SIGINT landed before it was ignored
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        close(node)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
