"""What the predictor does on each input, independent of rclpy's ``Node``: shared by the node and the bag replay.

:class:`PredictorCallbacks` turns messages into calls of the ROS-free
:class:`~stgnit_ros.core.service.PredictionService` and its results into
messages. The lifecycle node (``ros/node.py``) wires these callbacks to topics
and timers; the bag replay (``bags/replay.py``) drives them in bag time, without
importing the node.
"""

from __future__ import annotations

import time
import traceback
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

from stgnit_ros.core.service import BadMessage, Health, PredictionService, TickResult
from stgnit_ros.ros.costmap_message import predicted_cost_message
from stgnit_ros.ros.diagnostics import diagnostics_message
from stgnit_ros.ros.messages import occupancy_map_from_grid, track_update_from_markers
from stgnit_ros.ros.path_markers import predicted_paths_message
from stgnit_ros.ros.point_cloud import predicted_points_message
from stgnit_ros.ros.typed_output import UNAVAILABLE, load_types, predicted_people_message

NODE_NAME = "stgnit_predictor"
#: Seconds between ``/diagnostics`` reports (the node's steady timer; the replay's bag-time one).
DIAGNOSTICS_PERIOD_S = 1.0
#: Paths vanish this many periods after their tick if no newer message replaces or deletes them.
LIFETIME_PERIODS = 2.5


class PredictorCallbacks:
    """What the node does on each input, independent of rclpy's Node (shared with the bag replay)."""

    def __init__(self, service: PredictionService, name: str = NODE_NAME) -> None:
        self.service = service
        self.name = name
        self.lifetime_ns = round(service.config.period_ns * LIFETIME_PERIODS)
        #: Seconds per stage of the last tick: the service's stages and ``messages`` (building both outputs).
        self.tick_timings: dict[str, float] = {}
        self._reported: Health | None = None
        #: The last tick's ``predicted_costmap`` (OccupancyGrid) and ``predicted_people`` (None without stgnit_msgs).
        self.costmap: Any = None
        self.people: Any = None
        #: The typed output's message classes (``ros/typed_output.py``), or None and why not.
        self.people_types, self.people_problem = load_types()
        #: Build these two at each tick (the node clears them while nobody subscribes: they cost milliseconds).
        self.build_costmap = self.build_people = True

    def _guard(self, what: str, now_ns: int, fn: Any) -> Any:
        """Run ``fn``; an unexpected error is counted and logged, never raised into the executor."""
        try:
            return fn()
        except Exception as exc:  # noqa: BLE001 - the node must keep running
            self.service.reject("internal_error", 1, f"{what}: {exc!r}\n{traceback.format_exc()}", now_ns)
            return None

    def on_tracks(self, msg: Any, receive_ns: int) -> None:
        """A ``tracks`` MarkerArray arrived at ``receive_ns`` (clock time)."""
        self.on_track_update(self.track_update(msg, receive_ns), receive_ns)

    def track_update(self, msg: Any, receive_ns: int) -> Any:
        """The :class:`~stgnit_ros.core.tracks.TrackUpdate` of a ``tracks`` MarkerArray (None if converting failed: counted)."""
        namespaces = self.service.config.track_namespaces
        return self._guard("tracks", receive_ns, lambda: track_update_from_markers(msg, namespaces))

    def on_track_update(self, update: Any, receive_ns: int) -> None:
        """Ingest a converted tracker message (any input type) received at ``receive_ns``; None is skipped."""
        if update is not None:
            self._guard("tracks", receive_ns, lambda: self.service.ingest_tracks(update, receive_ns))

    def prepare_map(self, msg: Any, receive_ns: int) -> Any:
        """The slow half of :meth:`on_map`, safe off the executor thread (it changes no state).

        Returns what :meth:`install_map` takes: the converted map, a :class:`BadMessage`, or None.
        """

        def convert() -> Any:
            try:
                grid = occupancy_map_from_grid(msg, self.service.config.occupied_threshold)
            except BadMessage as exc:
                return exc
            return self.service.prepare_map(grid)

        try:
            return convert()
        except Exception as exc:  # noqa: BLE001 - counted when installed
            return RuntimeError(f"map: {exc!r}\n{traceback.format_exc()}")

    def install_map(self, prepared: Any, receive_ns: int) -> None:
        """The quick half of :meth:`on_map`: count a bad grid, or make the converted one current."""

        def install() -> None:
            if prepared is None:
                return
            if isinstance(prepared, BadMessage):
                self.service.reject(prepared.reason, 1, str(prepared), receive_ns)
            elif isinstance(prepared, Exception):
                self.service.reject("internal_error", 1, str(prepared), receive_ns)
            else:
                self.service.install_map(prepared)

        self._guard("map", receive_ns, install)

    def on_map(self, msg: Any, receive_ns: int) -> None:
        """A ``map`` OccupancyGrid arrived; bad grids are counted and skipped."""
        self.install_map(self.prepare_map(msg, receive_ns), receive_ns)

    def on_tick(self, tick_ns: int) -> tuple[TickResult, MarkerArray, PointCloud2] | None:
        """The timer fired (``tick_ns``: its scheduled time): predict, build both outputs."""
        start = time.perf_counter()

        def run() -> tuple[TickResult, MarkerArray, PointCloud2]:
            result = self.service.tick(tick_ns)
            built = time.perf_counter()
            out = result, predicted_paths_message(result, self.lifetime_ns), predicted_points_message(result, self.service.config)
            self.costmap = predicted_cost_message(result, self.service.config) if self.build_costmap else None
            if self.people_types is None:
                self.service.skipped[UNAVAILABLE] += 1
            self.people = predicted_people_message(result, self.people_types) if self.build_people and self.people_types else None
            self.tick_timings = {**self.service.tick_timings, "messages": time.perf_counter() - built}
            return out

        out = self._guard("tick", tick_ns, run)
        self.service.record_latency(time.perf_counter() - start)
        return out

    def on_diagnostics(self, now_ns: int) -> DiagnosticArray:
        """The health report; WARN when something new went wrong since the last report, or the service names a problem."""
        health = self.service.health()
        prev = self._reported
        problems = list(health.problems)
        if prev is not None and health.deadline_misses > prev.deadline_misses:
            problems.append(f"{health.deadline_misses - prev.deadline_misses} deadline misses")
        new_drops = {k: v - (prev.dropped.get(k, 0) if prev else 0) for k, v in health.dropped.items()}
        problems += [f"{n} dropped ({k})" for k, n in new_drops.items() if n > 0]
        if "not used" in health.map_state and not any("map" in p for p in problems):
            problems.append(f"map {health.map_state}")
        self._reported = health
        return diagnostics_message(health, now_ns, self.name, "; ".join(problems))
