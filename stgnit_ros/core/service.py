"""The predictor node's live state, ROS-free: the tick that turns held tracks and the map into predictions.

:class:`PredictionService` is what the rclpy node (``ros/node.py``) and the bag
replay (``bags/replay.py``) both drive: ``ingest_tracks`` with the observations
of one tracker message, ``ingest_map`` (or ``prepare_map`` off the timer thread,
then ``install_map``) with a grid, and ``tick(now)`` once per timer period,
which returns the predictions of that step. ``reconfigure`` changes the
run-time tunable parameters between ticks.

One tick: the held tracks are binned into their histories at the tick's t0
(``core/alignment.py``: the time grid, late stamps, clock jumps), the map is
taken in ``global_frame`` (``core/maps.py``, ``core/frames.py``), at most
``max_predicted_tracks`` tracks enter the model (most observed steps first; the
rest get fallback paths, ``over_max_predicted``), tracks farther than
``scene_split_m`` from every other are predicted as separate scenes
(``core/scenes.py``), and the paths of trackers that lag are continued to the
tick's t0.

Every observation or message that is not used is counted by reason
(:attr:`PredictionService.dropped` for bad input, :attr:`PredictionService.skipped`
for input that is legitimately ignored, such as label markers) and, for bad
input, warned about at most once per ``WARN_THROTTLE_S`` per reason
(``core/health.py``).

Modules: ``service_config`` (the parameters), ``tracks`` (input and buffers),
``track_store`` (admission, eviction, jump checks), ``alignment`` (time),
``frames`` (global frame), ``maps`` (the map), ``health`` (counters and
diagnostics), ``scenes`` (spatial groups), ``fallback`` (paths for tracks the
model does not predict), ``heap`` (the start-up heap out of the garbage
collector's full collections), this one (the service and its tick).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import fields, replace
from typing import Any

import numpy as np

from stgnit_ros.config import T_OBS, T_PRED
from stgnit_ros.core.alignment import TickClock, align_paths
from stgnit_ros.core.fallback import STATIONARY, fallback_paths
from stgnit_ros.core.frames import to_global_frame
from stgnit_ros.core.health import LATENCY_WINDOW, Counters, Health, LogFn, assemble_health, python_log
from stgnit_ros.core.heap import freeze_startup_heap
from stgnit_ros.core.history import complete_condition, observed_mask
from stgnit_ros.core.inference import BackendUnavailable
from stgnit_ros.core.maps import MapStore, PreparedMap
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.output_ids import PublishedTracks
from stgnit_ros.core.overrides import NODE_OVER_CHECKPOINT, describe, differences, effective_config
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.core.selection import fallback_tracks, model_input, predict_groups, scene_groups
from stgnit_ros.core.service_config import ServiceConfig, step_ns
from stgnit_ros.core.tick_result import TickResult
from stgnit_ros.core.track_store import TrackStore
from stgnit_ros.core.tracks import ALL_NAMESPACES, MAX_COORDINATE_M, MAX_TRACK_ID, BadMessage, TrackBuffers, TrackUpdate
from stgnit_ros.core.transforms import FrameLookup

__all__ = [
    "ALL_NAMESPACES", "MAX_COORDINATE_M", "MAX_TRACK_ID", "BadMessage", "Health", "LogFn", "PredictionService",
    "PreparedMap", "ServiceConfig", "TickResult", "TrackUpdate", "step_ns",
]


class PredictionService:
    """Live state of the predictor: feed it tracks and maps, call :meth:`tick` each period.

    Thread-safe: ``ingest_tracks``, ``install_map``, ``tick``, ``reconfigure`` and
    ``health`` hold one lock, so a parameter change applies between ticks;
    ``prepare_map`` changes nothing and may run on any thread.
    """

    def __init__(self, config: ServiceConfig, predictor: TwoPassPredictor, log: LogFn | None = None) -> None:
        if config.num_modes > predictor.num_modes:
            raise ValueError(f"num_modes = {config.num_modes} but the model predicts {predictor.num_modes} modes")
        self.log = log or python_log
        self.counters = Counters(self.log)
        #: Bad input by reason; ``skipped``: input legitimately ignored, by reason (both live in ``counters``).
        self.dropped = self.counters.dropped
        self.skipped = self.counters.skipped
        self.predictor = predictor
        #: The checkpoint's settings; the node's values of ``core/overrides.py`` replace some of them.
        self.trained = predictor.config
        self._lock = threading.RLock()
        self.step_ns = step_ns()
        self.tracks = TrackStore(config, self.counters, self.step_ns)
        self.clock = TickClock(self.step_ns)
        self.maps = MapStore()
        self.frame_lookup: FrameLookup | None = None
        self.deadline_misses = 0
        self.ticks = 0
        self.latencies: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.last_result: TickResult | None = None
        #: Seconds per stage of the last tick: ``buffers`` and the predictor's stages (see ``TwoPassPredictor.timings``).
        self.tick_timings: dict[str, float] = {}
        #: Output ids of the published tracks (``core/output_ids.py``), held back the horizon plus the markers' lifetime.
        self.published = PublishedTracks(config.max_tracks, T_PRED * self.step_ns + 3 * config.period_ns)
        self._reported_dropped: dict[str, int] = {}
        self.config = config
        self._apply(config)
        diffs = differences(config, self.trained)
        if diffs:
            self.log(logging.INFO, f"node parameters over the checkpoint's settings: {describe(diffs)}")

    @property
    def buffers(self) -> TrackBuffers:
        """The per-track rings (``max_tracks`` slots)."""
        return self.tracks.buffers

    @property
    def map(self) -> OccupancyMap | None:
        """The installed grid (None before the first)."""
        return self.maps.grid

    @property
    def obstacle_nodes(self) -> ObstacleNodes | None:
        """The installed grid's obstacle points."""
        return self.maps.nodes

    @property
    def observations_stored(self) -> int:
        """Observations written to the buffers so far (the rest of the input is in ``dropped`` / ``skipped``)."""
        return self.tracks.observations_stored

    @property
    def lags_ms(self) -> deque[float]:
        """Lag (ms) of recent tracker messages' newest stamp behind their receipt."""
        return self.tracks.lags_ms

    @property
    def missed_ticks(self) -> int:
        """Timer periods that passed with no tick (counted in ``deadline_misses`` too)."""
        return self.clock.missed_ticks

    @classmethod
    def from_config(cls, config: ServiceConfig, log: LogFn | None = None) -> PredictionService:
        """Load the model named by ``config`` and run it by ``config.backend`` (clear error if it does not exist
        or the backend is unavailable: :class:`core.inference.BackendUnavailable`)."""
        path = config.resolved_model_path()
        if not path.is_file():
            hint = "" if config.model_path else " (the shipped weights are missing: train them, or set model_path)"
            raise FileNotFoundError(f"model_path {str(path)!r} does not exist{hint}")
        try:
            predictor = TwoPassPredictor.load(path, config.device, backend=config.backend, threads=config.inference_threads)
        except BackendUnavailable:
            raise
        except (RuntimeError, AssertionError) as exc:  # bad device or file
            raise RuntimeError(f"cannot load {path} on device {config.device!r}: {exc}") from exc
        service = cls(config, predictor, log)
        freeze_startup_heap()
        return service

    # --- parameters ---------------------------------------------------------------

    def _apply(self, config: ServiceConfig) -> None:
        """Make ``config`` current: the predictor's edge, ordering and obstacle settings (``core/overrides.py``), the
        track store's limits, the map's threshold."""
        self.predictor.config = effective_config(config, self.trained)
        obstacles = self.predictor.config.obstacles
        threshold_changed = config.occupied_threshold != self.config.occupied_threshold
        self.config = config
        self._delay_ns = round(config.tick_delay_s * 1e9)
        self.tracks.configure(config)
        self.maps.configure(obstacles)
        grid = self.maps.grid
        if threshold_changed and grid is not None and grid.values is not None:
            prepared = self.prepare_map(grid.with_threshold(config.occupied_threshold))
            if not self.maps.is_current(prepared):  # the new threshold may occupy the same cells
                self.maps.install(prepared, obstacles, self.log)

    def reconfigure(self, changes: dict[str, Any]) -> None:
        """Change run-time tunable parameters (``ServiceConfig.RUNTIME_TUNABLE``), all or none, between ticks.

        Raises ValueError naming the parameter when a name is unknown or read-only,
        a value is out of range or of the wrong type, or ``num_modes`` exceeds the model's modes.
        """
        names = {f.name for f in fields(ServiceConfig)}
        unknown = sorted(set(changes) - names)
        if unknown:
            raise ValueError(f"unknown parameter(s) {unknown}")
        read_only = sorted(set(changes) - ServiceConfig.RUNTIME_TUNABLE)
        if read_only:
            raise ValueError(f"{', '.join(read_only)}: read-only at run time (needs a restart)")
        with self._lock:
            new = replace(self.config, **changes)  # validates ranges and types (ValueError naming the field)
            if new.num_modes > self.predictor.num_modes:
                raise ValueError(f"num_modes = {new.num_modes} but the model predicts {self.predictor.num_modes} modes")
            old = self.config
            diff = {k: (getattr(old, k), getattr(new, k)) for k in changes if getattr(old, k) != getattr(new, k)}
            self._apply(new)
        if diff:
            over = differences(self.config, self.trained)
            notes = {k: f" (checkpoint {'.'.join(NODE_OVER_CHECKPOINT[k])} {over[k][1]!r})" for k in diff if k in over}
            self.log(logging.INFO, "reconfigured: " + ", ".join(f"{k} {a!r} -> {b!r}{notes.get(k, '')}" for k, (a, b) in diff.items()))

    def set_frame_lookup(self, lookup: FrameLookup | None) -> None:
        """Where transforms to ``global_frame`` come from (tf2 in the node); None = accept ``global_frame`` only."""
        self.frame_lookup = lookup

    # --- logging and counting -------------------------------------------------

    def reject(self, reason: str, count: int, detail: str, now_ns: int) -> None:
        """Count ``count`` rejected items of ``reason`` and warn (throttled per reason)."""
        self.counters.reject(reason, count, detail, now_ns)

    def say_once(self, topic: str, level: int, text: str) -> None:
        self.counters.say_once(topic, level, text)

    def record_latency(self, seconds: float) -> None:
        """One tick callback took ``seconds`` (wall); longer than a period is a deadline miss."""
        self.latencies.append(seconds)
        if seconds > self.config.period_ns * 1e-9:
            self.deadline_misses += 1

    # --- clock ------------------------------------------------------------------

    def _clock_jumped_back(self, now_ns: int, last_ns: int | None, what: str) -> bool:
        if not TickClock.jumped_back(now_ns, last_ns):
            return False
        self.log(logging.WARNING, f"clock jumped back by {(last_ns - now_ns) / 1e9:.3f} s ({what}): clearing all tracks")
        self.tracks.clear()
        self.published.clear()
        self.clock.reset()
        return True

    def _count_missed(self, now_ns: int, stale_ns: int) -> None:
        last = self.clock.last_tick_ns
        missed = self.clock.count_missed(now_ns, self.config.period_ns, stale_ns)
        if missed:
            self.deadline_misses += missed
            self.counters.warn("missed_ticks", f"{missed} timer periods passed with no tick ({(now_ns - last) / 1e9:.2f} s since "
                               f"the last; {self.clock.missed_ticks} so far): counted as deadline misses", now_ns)

    # --- maps -------------------------------------------------------------------

    def prepare_map(self, grid: OccupancyMap) -> PreparedMap:
        """The slow half of :meth:`ingest_map`: convert ``grid`` to obstacle points (changes nothing; any thread).

        An identical grid (shape, resolution, origin, frame, cells) to the one
        installed is not converted again.
        """
        return self.maps.prepare(grid, self.predictor.config.obstacles)

    def install_map(self, prepared: PreparedMap) -> None:
        """The quick half of :meth:`ingest_map`: make a prepared grid current (atomic)."""
        with self._lock:
            if self.maps.is_current(prepared):
                self.skipped["map_unchanged"] += 1
                return
            self.maps.install(prepared, self.predictor.config.obstacles, self.log)

    def ingest_map(self, grid: OccupancyMap) -> None:
        """The latest grid wins; it is converted to obstacle points once, here (an identical one is skipped)."""
        self.install_map(self.prepare_map(grid))

    # --- input ------------------------------------------------------------------

    def ingest_tracks(self, update: TrackUpdate, receive_ns: int) -> None:
        """Store the observations of one tracker message received at ``receive_ns`` (``core/track_store.py``)."""
        receive_ns = int(receive_ns)
        with self._lock:
            self._clock_jumped_back(receive_ns, self.clock.last_receive_ns, "tracks received")
            self.clock.on_receive(receive_ns, self.log)
            self.tracks.ingest(update, receive_ns, self._to_global)

    def _to_global(self, positions: np.ndarray, frames: np.ndarray, stamps: np.ndarray, ok: np.ndarray, now_ns: int) -> None:
        to_global_frame(positions, frames, stamps, ok, self.config.global_frame, self.frame_lookup, self.reject, now_ns)

    # --- tick -------------------------------------------------------------------

    def tick(self, now_ns: int) -> TickResult:
        """Predict with the steps that end at ``now_ns - tick_delay_s`` (``now_ns``: the timer's scheduled time)."""
        with self._lock:
            return self._tick(int(now_ns))

    def _tick(self, now_ns: int) -> TickResult:
        start = time.perf_counter()
        cfg = self.config
        clock = self.clock
        self._clock_jumped_back(now_ns, clock.last_tick_ns, "timer")
        stale_ns = round(cfg.stale_timeout_s * 1e9)
        buf = self.buffers
        self._count_missed(now_ns, stale_ns)
        nominal_ns = now_ns - self._delay_ns
        slots = np.flatnonzero(buf.in_use)
        slots = slots[np.lexsort((buf.ns_index[slots], buf.ids[slots]))]
        stamp_ns, shift = clock.t0_shifts(buf, slots, nominal_ns, now_ns, self.tracks.receive_ns, round(cfg.max_latency_s * 1e9))
        stale = np.zeros(buf.capacity, dtype=bool)
        stale[slots] = stamp_ns - shift * self.step_ns - buf.last_stamp[slots] >= stale_ns
        clock.on_tick(now_ns, stamp_ns, stale_ns, int(stale.sum()), cfg.stale_timeout_s, self.log)
        if stale.any():
            self.skipped["stale_track"] += int(stale.sum())
        buf.release(np.flatnonzero(stale))
        kept = ~stale[slots]
        slots, shift = slots[kept], shift[kept]
        history = np.full((T_OBS, len(slots), 2), np.nan)
        for d in np.unique(shift).tolist():  # one binning per t0 (one, unless trackers lag differently)
            cols = np.flatnonzero(shift == d)
            history[:, cols] = buf.history(slots[cols], stamp_ns - d * self.step_ns, self.step_ns, cfg.history_sampling,
                                           cfg.history_tolerance_ns)
        in_window = observed_mask(history).any(axis=0)
        slots, history, shift = slots[in_window], history[:, in_window], shift[in_window]
        nodes = self.maps.usable(stamp_ns, cfg, self.frame_lookup, self.reject, self.say_once)
        model_in, predict = self._model_input(history, buf.first_stamp[slots], now_ns)
        groups = scene_groups(history[:, model_in], shift[model_in], cfg.scene_split_m)
        buffers_s = time.perf_counter() - start
        pred = predict_groups(self.predictor, history, model_in, predict, groups, nodes)
        pred.paths = align_paths(pred.paths, shift)
        self.tick_timings = {"buffers": buffers_s, **self.predictor.timings}
        k = cfg.num_modes
        finite = np.isfinite(pred.paths[:k]).all(axis=(0, 1, 3))
        self.reject("non_finite_prediction", int((pred.predicted & ~finite).sum()), "the model gave NaN/inf paths: not published", now_ns)
        predicted = pred.predicted & finite
        namespaces = np.asarray(buf.namespaces, dtype=object)[buf.ns_index[slots]]
        ids = buf.ids[slots[predicted]]
        fb = self._fallback_tracks(history, predicted, buf.last_stamp[slots], now_ns)
        fb_paths, fb_kind = fallback_paths(history[:, fb], shift=shift[fb])
        fb_ids = buf.ids[slots[fb]]
        pub = np.concatenate([np.flatnonzero(predicted), np.flatnonzero(fb)])
        out_ids, w_out, w_ns, w_ids = self.published.update(slots[pub], namespaces[pub], buf.ids[slots[pub]],
                                                             buf.first_stamp[slots[pub]], now_ns)
        self._check_duplicate_ids(out_ids, now_ns)
        self.ticks += 1
        result = TickResult(
            stamp_ns=stamp_ns,
            frame_id=cfg.global_frame,
            ids=ids,
            namespaces=namespaces[predicted],
            paths=pred.paths[:k][:, :, predicted],
            incomplete=~complete_condition(history[:, predicted]),
            scene_ids=buf.ids[slots],
            scene_namespaces=namespaces,
            history=history,
            predicted=predicted,
            obstacles=pred.obstacles,
            first_pass_only=nodes is None,
            withdrawn_ids=w_ids,
            withdrawn_namespaces=w_ns,
            withdrawn_output_ids=w_out,
            output_ids=out_ids[: len(ids)],
            fallback_output_ids=out_ids[len(ids):],
            probabilities=pred.probabilities[:k][:, predicted],
            ranked=bool(getattr(self.predictor, "ranked", False)),
            guess_first=getattr(self.predictor, "lead", None) is not None,
            fallback_ids=fb_ids,
            fallback_namespaces=namespaces[fb],
            fallback_paths=fb_paths,
            fallback_kind=fb_kind,
            fallback_radius=np.where(fb_kind == STATIONARY, cfg.fallback_radius_m, 0.0).astype(np.float64),
            latency_ns=nominal_ns - stamp_ns,
            scene_groups=int(groups.max()) + 1 if len(groups) else 0,
            t0_shift_steps=shift,
        )
        self.last_result = result
        return result

    def _model_input(self, history: np.ndarray, first_stamp: np.ndarray, now_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """:func:`core.selection.model_input` under ``max_predicted_tracks``; those left out are counted."""
        cap = self.config.max_predicted_tracks
        chosen, predict, over = model_input(history, first_stamp, cap)
        self.reject("over_max_predicted", over, f"more than max_predicted_tracks = {cap} tracks meet the condition: "
                    "the rest get fallback paths", now_ns)
        return chosen, predict

    def _fallback_tracks(self, history: np.ndarray, predicted: np.ndarray, last_stamp: np.ndarray, now_ns: int) -> np.ndarray:
        """``[S]`` bool: :func:`core.selection.fallback_tracks` (none without ``publish_fallback``); those left out counted."""
        if not self.config.publish_fallback:
            return np.zeros(len(predicted), dtype=bool)
        cap = self.config.max_predicted_tracks
        fb, left_out = fallback_tracks(history, predicted, last_stamp, cap)
        self.reject("over_max_fallback", left_out, f"more than max_predicted_tracks = {cap} tracks need a fallback "
                    "path: those seen least are left out", now_ns)
        return fb

    def _check_duplicate_ids(self, ids: np.ndarray, now_ns: int) -> None:
        _, counts = np.unique(ids, return_counts=True)
        dup = int((counts - 1).sum())
        self.reject("duplicate_output_id", dup, "two published tracks got one output id (an internal error)", now_ns)

    # --- health -----------------------------------------------------------------

    def health(self) -> Health:
        """Figures for /diagnostics; ``problems`` explains what went wrong since the previous call."""
        with self._lock:
            health = assemble_health(
                self.config, self.counters, self._reported_dropped, self.last_result, self.latencies, self.lags_ms,
                self.maps.state(self.config), self.maps.problem, len(self.buffers), self.deadline_misses, self.ticks,
                self.missed_ticks, bool(getattr(self.predictor, "ranked", False)), getattr(self.predictor, "lead", None) is not None)
            self._reported_dropped = dict(self.dropped)
            return health
