"""The predictor node's live state, ROS-free: track buffers, the map, the predictor.

:class:`PredictionService` is what the rclpy node (``ros/node.py``) and the bag
replay (``bags/replay.py``) both drive: ``ingest_tracks`` with the observations
of one tracker message, ``ingest_map`` (or ``prepare_map`` off the timer thread,
then ``install_map``) with a grid, and ``tick(now)`` once per timer period,
which returns the predictions of that step. ``reconfigure`` changes the
run-time tunable parameters between ticks.

Time grid. Steps are ``STEP_S`` (0.4 s) long and end at the ticks: a tick at
time ``tau`` predicts with the 8 steps ending at ``tau - tick_delay_s`` (so
detections that arrive up to ``tick_delay_s`` late still count at t0); step
``j`` covers ``(end_j - 0.4 s, end_j]``. A track is observed at a step if a
detection stamped inside it arrived (the latest stamp wins). The buffers keep
raw stamped detections and bin them at each tick, so the grid follows the
timer exactly whatever its phase (a sim-time timer only shows its phase when
it first fires). A clock that goes backwards clears everything.

Late stamps (a camera pipeline, a tracker on another machine). Histories are
aligned to the tracks' own stamps, per tracker (marker namespace): while a
namespace sends (a message in the last step) and its newest detection lags
the nominal t0 by a step or more and at most ``max_latency_s``, its t0 is the
step that holds that detection (whole steps back, so the grid keeps the
timer's phase). The tick's t0 (``TickResult.stamp_ns``) is the latest of the
namespaces' t0s and never earlier than the previous tick's: one lagging
tracker alone moves the output back (``latency_ns``) and is predicted in full;
next to a prompt tracker it is predicted at its own t0 as a scene of its own,
and its paths are continued to the tick's t0 (the steps already past dropped,
each mode extended at its last velocity; ``t0_shift_steps``). A detection
lagging its receipt by more than ``max_latency_s`` is dropped
(``stamp_too_late``, warned); ``Health.input_lag_ms`` is the median lag and
``Health.problems`` says when it is beyond the tolerance.

Frames. Histories live in ``global_frame``; each observation's own frame is
checked: in ``global_frame`` it is stored as is, otherwise it is transformed at
its stamp with the frame lookup (``set_frame_lookup``, tf2 in the node) or,
with none or no transform known, counted (``frame_not_global`` /
``no_transform``) and warned naming both frames. A map in another frame is
used through the lookup at each tick's stamp (``map_frame_not_global`` /
``map_no_transform`` otherwise). Outputs are always in ``global_frame``.

Load. ``max_tracks`` slots: when full, a new track may replace an unconfirmed
track (seen at one step only; its own namespace's only once it went a step
unseen) or a track of a namespace holding more than its share (capacity / held
namespaces), never an established track of a namespace within its share; the
rest is refused (``refused_new_track``) and evictions are counted
(``evicted_max_tracks``). At most ``max_predicted_tracks`` tracks enter the
model per tick (most observed steps first); the rest get fallback paths
(``over_max_predicted``). Tracks farther than ``scene_split_m`` from every
other are predicted as separate scenes (``core/scenes.py``) and a detection
implying a move faster than ``max_speed_mps`` is rejected (``impossible_jump``;
three in a row restart the track), so a glitch marker cannot move the others'
predictions.

Every observation or message that is not used is counted by reason
(:attr:`PredictionService.dropped` for bad input, :attr:`PredictionService.skipped`
for input that is legitimately ignored, such as label markers) and, for bad
input, warned about at most once per ``WARN_THROTTLE_S`` per reason
(``core/health.py``).

Modules: ``service_config`` (the parameters), ``tracks`` (input and buffers),
``health`` (counters and diagnostics), ``transforms`` (frames), ``scenes``
(spatial groups), ``fallback`` (paths for tracks the model does not predict),
this one (the service and its tick). Every name this module exported before
the split is re-exported here.
"""

from __future__ import annotations

import gc
import hashlib
import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from stgnit_ros.config import T_OBS, T_PRED
from stgnit_ros.core.fallback import STATIONARY, fallback_paths
from stgnit_ros.core.health import LATENCY_WINDOW, WARN_THROTTLE_S, Counters, Health, LogFn, python_log
from stgnit_ros.core.history import complete_condition, last_observed, observed_mask, prediction_condition
from stgnit_ros.core.inference import BackendUnavailable
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap
from stgnit_ros.core.predictor import Prediction, TwoPassPredictor
from stgnit_ros.core.scenes import spatial_groups
from stgnit_ros.core.service_config import ServiceConfig, _param, step_ns
from stgnit_ros.core.tracks import (
    _EMPTY,
    ALL_NAMESPACES,
    MAX_COORDINATE_M,
    MAX_TRACK_ID,
    RING_SIZE,
    BadMessage,
    TrackBuffers,
    TrackKey,
    TrackUpdate,
)
from stgnit_ros.core.transforms import FrameLookup, Transform2D

__all__ = [
    "ALL_NAMESPACES", "LATENCY_WINDOW", "MAX_COORDINATE_M", "MAX_TRACK_ID", "RING_SIZE", "WARN_THROTTLE_S",
    "BadMessage", "Counters", "FrameLookup", "Health", "LogFn", "PredictionService", "PreparedMap", "ServiceConfig",
    "TickResult", "TrackBuffers", "TrackKey", "TrackUpdate", "Transform2D", "_param", "freeze_startup_heap", "step_ns",
    "_EMPTY",
]

#: Tracker messages whose lag is kept for ``Health.input_lag_ms``.
LAG_WINDOW = 50
#: Impossible jumps in a row after which a track restarts at the new position (the tracker re-used the id).
JUMPS_TO_RESTART = 3
#: Shortest time between two detections used for their speed (stamps of one tracker message can coincide).
MIN_JUMP_DT_NS = 50_000_000
#: Reasons whose growth since the last health report is named in ``Health.problems`` with an explanation.
_EXPLAINED = {
    "frame_not_global": "tracks in a frame other than global_frame and no transform source (tf2): not used",
    "no_transform": "tracks in a frame with no transform to global_frame at their stamp: not used",
    "refused_new_track": "max_tracks is full of established tracks: new tracks are refused",
    "over_max_predicted": "more tracks than max_predicted_tracks: the rest get fallback paths",
    "impossible_jump": "detections implying a move faster than max_speed_mps: rejected",
}


def freeze_startup_heap() -> None:
    """Take what exists now (torch, the model, rclpy) out of the garbage collector's full collections.

    A full (generation 2) collection walks every tracked object: with torch and
    rclpy loaded that is over 200 000 objects and about 120 ms on a 2-core
    machine, every few hundred ticks: a p99 of 120 ms for a 5 ms tick
    (``stgnit-bench``). After ``gc.freeze()`` it walks only what was made later.
    """
    gc.collect()
    gc.freeze()


def _empty_ids() -> np.ndarray:
    return np.zeros(0, dtype=np.int64)


def _empty_objects() -> np.ndarray:
    return np.zeros(0, dtype=object)


@dataclass
class TickResult:
    """Predictions of one tick (``P`` predicted tracks, ``S`` tracks in the scene, ``F`` fallbacks).

    Attributes:
        stamp_ns: prediction time: the end of the t0 step; future step ``j`` is at
            ``stamp_ns + (j + 1) * 0.4 s``. Earlier than the nominal t0 by
            ``latency_ns`` when the tracks' stamps lag (module docstring).
        frame_id: ``global_frame``, always (the tracks, the paths, the fallbacks).
        ids: ``[P]`` int64 ids of the predicted tracks; namespaces: ``[P]`` their
            marker namespaces (object array of str).
        paths: ``[K, T_PRED, P, 2]`` predicted positions, mode 0 first (the single guess, or the most likely mode).
        incomplete: ``[P]`` bool, history had a gap.
        scene_ids, scene_namespaces: ``[S]`` every track with an observation in the
            window; history: ``[T_OBS, S, 2]`` their histories; predicted: ``[S]`` bool.
        obstacles: ``[M, 2]`` obstacle nodes used in the second pass.
        first_pass_only: no usable map (none yet, no transform, or use_obstacles off).
        withdrawn_ids: ids published at the previous tick (as model or fallback paths) and not now.
        probabilities: ``[K, P]`` probability of each mode (1/K each when the model does not rank them).
        ranked: the model scores its modes (``probabilities`` are learned).
        guess_first: mode 0 is the model's single guess (``ModelConfig.guess_mode``: trained for the least
            expected error), the other modes follow by probability; False: mode 0 is the most probable.
        fallback_ids, fallback_namespaces: ``[F]`` tracks in the window the model did not
            predict (when ``publish_fallback``); fallback_paths: ``[T_PRED, F, 2]``;
            fallback_kind: ``[F]`` ``"cv"`` | ``"stationary"``; fallback_radius: ``[F]`` m
            (``fallback_radius_m`` for stationary ones, 0 for cv).
        latency_ns: how far t0 was moved back for lagging stamps (whole steps; 0 normally).
        scene_groups: scenes predicted separately (spatial groups, and trackers at different t0s).
        t0_shift_steps: ``[S]`` steps by which a track's own t0 precedes ``stamp_ns`` (its tracker lags more than the
            others): its history ends there, and its paths (model or fallback) are continued to the tick's t0.
    """

    stamp_ns: int
    frame_id: str
    ids: np.ndarray
    namespaces: np.ndarray
    paths: np.ndarray
    incomplete: np.ndarray
    scene_ids: np.ndarray
    scene_namespaces: np.ndarray
    history: np.ndarray
    predicted: np.ndarray
    obstacles: np.ndarray
    first_pass_only: bool
    withdrawn_ids: np.ndarray
    probabilities: np.ndarray | None = None
    ranked: bool = False
    guess_first: bool = False
    fallback_ids: np.ndarray = field(default_factory=_empty_ids)
    fallback_namespaces: np.ndarray = field(default_factory=_empty_objects)
    fallback_paths: np.ndarray = field(default_factory=lambda: np.zeros((T_PRED, 0, 2)))
    fallback_kind: np.ndarray = field(default_factory=_empty_objects)
    fallback_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    latency_ns: int = 0
    scene_groups: int = 0
    t0_shift_steps: np.ndarray = field(default_factory=_empty_ids)

    def __post_init__(self) -> None:
        if self.probabilities is None:
            k, _, p, _ = self.paths.shape
            self.probabilities = np.full((k, p), 1.0 / max(k, 1))

    @property
    def keys(self) -> list[TrackKey]:
        """``[P]`` keys ``(namespace, id)`` of the predicted tracks."""
        return list(zip(self.namespaces.tolist(), self.ids.tolist()))


@dataclass
class PreparedMap:
    """A grid converted for the service (:meth:`PredictionService.prepare_map`), ready to install.

    ``nodes`` is None when ``unchanged``: the grid is the one already installed.
    """

    grid: OccupancyMap
    digest: str
    nodes: ObstacleNodes | None
    unchanged: bool = False


def map_digest(grid: OccupancyMap) -> str:
    """A hash of everything that makes a grid: shape, resolution, origin, frame and cells."""
    h = hashlib.blake2b(digest_size=16)
    h.update(repr((grid.occupied.shape, float(grid.resolution), grid.origin.tolist(), grid.frame_id)).encode())
    h.update(np.packbits(grid.occupied).tobytes())
    return h.hexdigest()


def _align(paths: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """``paths [K, T_pred, S, 2]`` predicted from t0s ``shift [S]`` steps before the tick's, as from the tick's t0:
    the first ``shift`` steps (already past) are dropped and each mode is continued at its last velocity."""
    if not shift.any():
        return paths
    out = paths.copy()
    t_pred = paths.shape[1]
    for d in np.unique(shift[shift > 0]).tolist():
        cols = np.flatnonzero(shift == d)
        p = paths[:, :, cols]
        d = min(d, t_pred - 2)
        vel = p[:, -1] - p[:, -2]  # [K, n, 2]
        tail = p[:, -1][:, None] + np.arange(1, d + 1)[None, :, None, None] * vel[:, None]
        out[:, :, cols] = np.concatenate([p[:, d:], tail], axis=1)
    return out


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
        self._trained_limits = {k: getattr(predictor.config.model, k) for k in config.graph_limits()}
        self._lock = threading.RLock()
        self.buffers = TrackBuffers(config.max_tracks)
        self.step_ns = step_ns()
        self.map: OccupancyMap | None = None
        self.obstacle_nodes: ObstacleNodes | None = None
        self._map_digest: str | None = None
        self.frame_lookup: FrameLookup | None = None
        self.deadline_misses = 0
        self.missed_ticks = 0
        self.ticks = 0
        #: Observations written to the buffers so far (the rest of the input is in ``dropped`` / ``skipped``).
        self.observations_stored = 0
        self.latencies: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self.lags_ms: deque[float] = deque(maxlen=LAG_WINDOW)
        self.last_result: TickResult | None = None
        #: Seconds per stage of the last tick: ``buffers`` and the predictor's stages (see ``TwoPassPredictor.timings``).
        self.tick_timings: dict[str, float] = {}
        self._last_tick_ns: int | None = None
        self._last_anchor_ns: int | None = None
        self._last_receive_ns: int | None = None
        #: Receive time of the latest stored observation per namespace (a lagging source is told from a stopped one).
        self._ns_receive_ns: dict[str, int] = {}
        self._silence_warned = False
        self._published_ids = np.zeros(0, dtype=np.int64)
        self._reported_dropped: dict[str, int] = {}
        self._map_problem = ""
        self.config = config
        self._apply(config)
        limits = config.graph_limits()
        if limits != self._trained_limits:
            self.log(logging.INFO, f"edges: {limits} (node parameters) instead of the checkpoint's {self._trained_limits}")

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
        """Make ``config`` current: the predictor's edge, ordering and obstacle settings, the derived figures."""
        predictor = self.predictor
        obstacles = replace(  # the checkpoint's other obstacle settings (cell size, stop layer) are kept
            predictor.config.obstacles,
            enabled=config.use_obstacles,
            od=config.obstacle_distance,
            max_nodes=config.max_obstacle_nodes,
            occupied_threshold=config.occupied_threshold,
        )
        predictor.config = replace(
            predictor.config,
            model=replace(predictor.config.model, **config.graph_limits()),
            ordering=replace(predictor.config.ordering, enabled=config.use_clustering),
            obstacles=obstacles,
        )
        threshold_changed = config.occupied_threshold != self.config.occupied_threshold
        self.config = config
        self._delay_ns = round(config.tick_delay_s * 1e9)
        if self.obstacle_nodes is not None:
            self.obstacle_nodes.config = obstacles
        if threshold_changed and self.map is not None and self.map.values is not None:
            self._install(self.prepare_map(self.map.with_threshold(config.occupied_threshold)))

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
            self.log(logging.INFO, "reconfigured: " + ", ".join(f"{k} {a!r} -> {b!r}" for k, (a, b) in diff.items()))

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
        if last_ns is None or now_ns >= last_ns:
            return False
        self.log(logging.WARNING, f"clock jumped back by {(last_ns - now_ns) / 1e9:.3f} s ({what}): clearing all tracks")
        self.buffers.clear()
        self._published_ids = np.zeros(0, dtype=np.int64)
        self._last_tick_ns = None
        self._last_anchor_ns = None
        self._last_receive_ns = None
        self._ns_receive_ns.clear()
        return True

    # --- frames -------------------------------------------------------------------

    def _transform_to_global(self, frame: str, stamp_ns: int) -> tuple[Transform2D | None, str]:
        """The transform from ``frame`` to ``global_frame`` at ``stamp_ns``, or ``(None, reason)``."""
        target = self.config.global_frame
        if frame == target:
            return Transform2D.identity(target), ""
        if self.frame_lookup is None:
            return None, "frame_not_global"
        try:
            tf = self.frame_lookup(target, frame, int(stamp_ns))
        except Exception:  # noqa: BLE001 - a failing lookup is a missing transform
            tf = None
        return (tf, "") if tf is not None else (None, "no_transform")

    def _to_global_frame(self, positions: np.ndarray, frames: np.ndarray, stamps: np.ndarray, ok: np.ndarray,
                         now_ns: int) -> None:
        """Transform in place the ``ok`` observations not in ``global_frame``; clear ``ok`` where impossible (counted)."""
        target = self.config.global_frame
        other = ok & (frames != target)
        if not other.any():
            return
        idx = np.flatnonzero(other)
        names, frame_code = np.unique(frames[idx].astype(str), return_inverse=True)
        pairs, group = np.unique(np.stack([frame_code.reshape(-1), stamps[idx]], axis=1), axis=0, return_inverse=True)
        group = group.reshape(-1)
        for g, (code, stamp) in enumerate(pairs.tolist()):  # one lookup per (frame, stamp), not per track
            frame = str(names[code])
            tf, reason = self._transform_to_global(frame, stamp)
            rows = idx[group == g]
            if tf is None:
                how = "no tf2 in this process" if reason == "frame_not_global" else f"no transform at stamp {stamp / 1e9:.3f}"
                self.reject(reason, len(rows), f"tracks in frame '{frame}', global_frame is '{target}' ({how})", now_ns)
                ok[rows] = False
            else:
                positions[rows] = tf.apply(positions[rows])

    # --- maps -------------------------------------------------------------------

    def prepare_map(self, grid: OccupancyMap) -> PreparedMap:
        """The slow half of :meth:`ingest_map`: convert ``grid`` to obstacle points (changes nothing; any thread).

        An identical grid (shape, resolution, origin, frame, cells) to the one
        installed is not converted again.
        """
        digest = map_digest(grid)
        if digest == self._map_digest:
            return PreparedMap(grid, digest, None, unchanged=True)
        return PreparedMap(grid, digest, ObstacleNodes(grid, self.predictor.config.obstacles))

    def install_map(self, prepared: PreparedMap) -> None:
        """The quick half of :meth:`ingest_map`: make a prepared grid current (atomic)."""
        with self._lock:
            if prepared.unchanged or prepared.digest == self._map_digest or prepared.nodes is None:
                self.skipped["map_unchanged"] += 1
                return
            self._install(prepared)

    def _install(self, prepared: PreparedMap) -> None:
        grid = prepared.grid
        prepared.nodes.config = self.predictor.config.obstacles
        self.map, self.obstacle_nodes, self._map_digest = grid, prepared.nodes, prepared.digest
        self.log(logging.INFO, f"map {grid.occupied.shape[1]}x{grid.occupied.shape[0]} at {grid.resolution} m in frame "
                 f"'{grid.frame_id}': {len(prepared.nodes.points)} obstacle points")

    def ingest_map(self, grid: OccupancyMap) -> None:
        """The latest grid wins; it is converted to obstacle points once, here (an identical one is skipped)."""
        self.install_map(self.prepare_map(grid))

    # --- input ------------------------------------------------------------------

    def ingest_tracks(self, update: TrackUpdate, receive_ns: int) -> None:
        """Store the observations of one tracker message received at ``receive_ns``."""
        receive_ns = int(receive_ns)
        with self._lock:
            self._clock_jumped_back(receive_ns, self._last_receive_ns, "tracks received")
            if self._silence_warned:
                self._silence_warned = False
                if self._last_receive_ns is not None:
                    self.log(logging.INFO, f"tracks again after {(receive_ns - self._last_receive_ns) / 1e9:.1f} s")
            self._last_receive_ns = receive_ns
            self.skipped.update(update.skipped)
            for reason, count in update.dropped.items():
                self.reject(reason, count, "tracks message", receive_ns)
            observed = set(update.keys)
            if update.clear:
                gone = [s for s in np.flatnonzero(self.buffers.in_use) if self.buffers.key(s) not in observed]
                self.buffers.release(np.asarray(gone, dtype=np.int64))
            ended = self.buffers.find([k for k in update.ended if k not in observed])
            if (ended < 0).any():
                self.skipped["delete_unknown_track"] += int((ended < 0).sum())
            self.buffers.release(ended[ended >= 0])
            if update.keys:
                self._store(update, receive_ns)

    def _store(self, update: TrackUpdate, receive_ns: int) -> None:
        n = len(update.keys)
        stamps = np.asarray(update.stamps_ns, dtype=np.int64).copy()
        unstamped = stamps == 0
        if unstamped.any():
            self.say_once("zero_stamp", logging.WARNING, "tracks with a zero stamp: using the receive time instead (warned once)")
            self.skipped["zero_stamp"] += int(unstamped.sum())
            stamps[unstamped] = receive_ns
        if (~unstamped).any():
            self.lags_ms.append((receive_ns - int(stamps[~unstamped].max())) / 1e6)
        positions = np.asarray(update.positions, dtype=np.float64).reshape(n, 2).copy()
        ids = np.array([k[1] for k in update.keys], dtype=np.int64)
        frames = np.asarray(update.frame_ids, dtype=object)
        window_ns = (T_OBS + 1) * self.step_ns + self._delay_ns
        late_ns = round(self.config.max_latency_s * 1e9)
        checks = [
            ("non_finite_position", ~np.isfinite(positions).all(axis=1), "NaN or inf position"),
            ("position_out_of_range", ~(np.abs(positions) <= MAX_COORDINATE_M).all(axis=1), f"|x| or |y| above {MAX_COORDINATE_M:g} m"),
            ("id_out_of_range", (ids < 0) | (ids > MAX_TRACK_ID), f"track id outside [0, {MAX_TRACK_ID}]"),
            ("empty_frame_id", frames == "", "marker without header.frame_id"),
            ("stamp_too_old", stamps < receive_ns - window_ns, "stamp older than the history window"),
            ("stamp_too_late", stamps < receive_ns - late_ns,
             f"stamp lags the clock by more than max_latency_s = {self.config.max_latency_s} s (this message's newest by "
             f"{self.lags_ms[-1] / 1e3 if self.lags_ms else 0.0:.2f} s; clocks of two machines, or a slow pipeline?)"),
            ("stamp_in_future", stamps > receive_ns + self.step_ns, "stamp ahead of the clock (use_sim_time mismatch?)"),
        ]
        ok = np.ones(n, dtype=bool)
        for reason, bad, detail in checks:
            bad = bad & ok
            self.reject(reason, int(bad.sum()), detail, receive_ns)
            ok &= ~bad
        self._to_global_frame(positions, frames, stamps, ok, receive_ns)
        keep = np.flatnonzero(ok)
        keys = [update.keys[i] for i in keep]
        buf = self.buffers
        slots = buf.find(keys)
        held = slots >= 0
        late = np.zeros(len(keep), dtype=bool)
        late[held] = stamps[keep[held]] < buf.last_stamp[slots[held]]
        self.reject("stamp_out_of_order", int(late.sum()), "stamp older than the track's previous detection", receive_ns)
        jump = self._jumps(slots, stamps[keep], positions[keep], held & ~late, receive_ns)
        new = np.flatnonzero(~held)
        if len(new):
            slots[new] = self._create_slots([keys[i] for i in new], receive_ns, protect=slots[held])
        use = ~late & ~jump & (slots >= 0)
        idx = keep[use]
        buf.observe(slots[use], stamps[idx], positions[idx])
        self.observations_stored += len(idx)
        for k in np.unique(buf.ns_index[slots[use]]).tolist():
            self._ns_receive_ns[buf.namespaces[k]] = receive_ns
        if len(self._ns_receive_ns) > 2 * len(buf.namespaces) + 16:  # a tracker that makes up namespaces
            self._ns_receive_ns = {name: self._ns_receive_ns[name] for name in buf.namespaces if name in self._ns_receive_ns}

    def _jumps(self, slots: np.ndarray, stamps: np.ndarray, positions: np.ndarray, check: np.ndarray, now_ns: int) -> np.ndarray:
        """``[N]`` bool: detections of held tracks (``check``) implying a speed above ``max_speed_mps`` (rejected).

        After ``JUMPS_TO_RESTART`` in a row a track restarts at the new position instead (its ring is emptied).
        """
        buf = self.buffers
        jump = np.zeros(len(slots), dtype=bool)
        rows = np.flatnonzero(check)
        if not len(rows):
            return jump
        s = slots[rows]
        dt = np.maximum(stamps[rows] - buf.last_stamp[s], MIN_JUMP_DT_NS) * 1e-9
        speed = np.linalg.norm(positions[rows] - buf.last_position[s], axis=1) / dt
        fast = speed > self.config.max_speed_mps  # NaN (no previous position) is not fast
        if not fast.any():
            return jump
        buf.jumps[s[fast]] += 1
        restart = fast & (buf.jumps[s] >= JUMPS_TO_RESTART)
        if restart.any():
            buf.reset(s[restart])
            self.skipped["track_restarted"] += int(restart.sum())
            self.counters.warn("track_restarted", f"{int(restart.sum())} tracks jumped {JUMPS_TO_RESTART} times in a row: "
                               "restarted at the new position (the tracker re-used their ids?)", now_ns)
        rejected = fast & ~restart
        jump[rows[rejected]] = True
        self.reject("impossible_jump", int(rejected.sum()),
                    f"a detection implies a move faster than max_speed_mps = {self.config.max_speed_mps} m/s "
                    f"(fastest {float(speed[rejected].max()) if rejected.any() else 0.0:.3g} m/s)", now_ns)
        return jump

    def _create_slots(self, keys: list[TrackKey], now_ns: int, protect: np.ndarray) -> np.ndarray:
        """Slots for new tracks (``[N]``, -1 where refused); when full, evicts per the module's load policy,
        never the ``protect`` slots (tracks observed in the same message)."""
        buf = self.buffers
        slots = np.full(len(keys), -1, dtype=np.int64)
        by_ns: dict[str, list[int]] = {}
        for i, key in enumerate(keys):
            by_ns.setdefault(key[0], []).append(i)
        refused = 0
        for ns, members in by_ns.items():
            needed = len(members) - int((~buf.in_use).sum())
            if needed > 0:
                self._evict_for(ns, needed, now_ns, protect)
            made = buf.create([keys[i] for i in members])
            slots[np.asarray(members[: len(made)], dtype=np.int64)] = made
            refused += len(members) - len(made)
        self.reject("refused_new_track", refused, f"max_tracks = {buf.capacity} is full of established tracks (or of "
                    "tracks of a namespace within its share): new tracks refused", now_ns)
        return slots

    def _evict_for(self, ns: str, needed: int, now_ns: int, protect: np.ndarray) -> None:
        """Free up to ``needed`` slots for new tracks of namespace ``ns``.

        Candidates, in this order: unconfirmed tracks of namespaces over their share
        (capacity / held namespaces), ``ns``'s own unconfirmed tracks unseen for a step,
        then established tracks of namespaces over their share; an over-share namespace
        gives up at most its excess, and ``ns`` takes others' slots only while within its share.
        """
        buf = self.buffers
        held = np.flatnonzero(buf.in_use)
        if not len(held):
            return
        names = np.asarray(buf.namespaces, dtype=object)
        ns_of = buf.ns_index[held]
        counts = np.bincount(ns_of, minlength=len(names))
        own = buf._ns_lookup.get(ns, -1)
        n_active = int((counts > 0).sum()) + (own < 0 or counts[own] == 0)
        share = max(buf.capacity // max(n_active, 1), 1)
        own_count = int(counts[own]) if own >= 0 else 0
        excess = np.maximum(counts - share, 0)
        if own >= 0:
            excess[own] = 0
        if own_count >= share:
            excess[:] = 0  # over its own share: it may only replace its own unconfirmed tracks
        established = buf.established(self.step_ns)[held]
        unseen_step = now_ns - buf.last_stamp[held] >= self.step_ns
        free_to_take = np.ones(len(held), dtype=bool)
        free_to_take[np.isin(held, protect)] = False
        tier = np.full(len(held), 9)
        over = excess[ns_of] > 0
        tier[over & ~established] = 0
        tier[(ns_of == own) & ~established & unseen_step] = 1
        tier[over & established] = 2
        cand = np.flatnonzero(free_to_take & (tier < 9))
        if not len(cand):
            return
        cand = cand[np.lexsort((buf.last_stamp[held[cand]], tier[cand]))]
        # an over-share namespace gives up at most its excess (rank within its namespace < excess)
        cand_ns = ns_of[cand]
        order = np.argsort(cand_ns, kind="stable")
        sorted_ns = cand_ns[order]
        first = np.searchsorted(sorted_ns, sorted_ns, side="left")
        rank = np.empty(len(cand), dtype=np.int64)
        rank[order] = np.arange(len(cand)) - first
        limited = (tier[cand] == 1) | (rank < excess[cand_ns])
        victims = held[cand[limited][:needed]]
        if len(victims):
            detail = (f"max_tracks = {buf.capacity} is full: forgot unconfirmed tracks or those of a namespace over its "
                      f"share ({share} of {n_active} namespaces) for new tracks of '{ns}'")
            self.reject("evicted_max_tracks", len(victims), detail, now_ns)
            buf.release(victims)

    # --- tick -------------------------------------------------------------------

    def _t0_shifts(self, slots: np.ndarray, nominal_ns: int) -> tuple[int, np.ndarray]:
        """The tick's t0 (``stamp_ns``) and, per track of ``slots [S]``, how many steps before it its own t0 is.

        Per namespace (a tracker): while it sends (a message within the last step) and its newest detection lags the
        nominal t0 by a step or more and at most max_latency_s, its t0 is the step that holds that detection; otherwise
        the nominal t0. The tick's t0 is the latest of them (never earlier than the previous tick's), so one lagging
        tracker alone moves the whole output back, and next to a prompt one it is predicted at its own t0.
        """
        buf = self.buffers
        step = self.step_ns
        now_ns = nominal_ns + self._delay_ns
        ns_of = buf.ns_index[slots]
        t0 = np.full(len(buf.namespaces), nominal_ns, dtype=np.int64)
        if len(slots):
            newest = np.full(len(buf.namespaces), _EMPTY, dtype=np.int64)
            np.maximum.at(newest, ns_of, buf.last_stamp[slots])
            receiving = np.array([now_ns - self._ns_receive_ns.get(name, now_ns - 2 * step) <= step for name in buf.namespaces])
            lag = nominal_ns - np.where(newest == _EMPTY, nominal_ns, newest)
            late = receiving & (newest != _EMPTY) & (lag >= step) & (lag <= round(self.config.max_latency_s * 1e9))
            t0[late] = nominal_ns - (lag[late] // step) * step
        held = np.unique(ns_of)
        stamp = int(t0[held].max()) if len(held) else nominal_ns
        if self._last_anchor_ns is not None and stamp < self._last_anchor_ns:
            back = -((self._last_anchor_ns - stamp) // -step)  # never go back: whole steps forward again
            stamp = min(stamp + back * step, nominal_ns)
        shift = np.maximum((stamp - t0[ns_of]) // step, 0)
        return stamp, shift.astype(np.int64)

    def _count_missed(self, now_ns: int, stale_ns: int) -> None:
        if self._last_tick_ns is None:
            return
        gap = now_ns - self._last_tick_ns
        period = self.config.period_ns
        missed = int(round(gap / period)) - 1
        if missed > 0 and gap <= stale_ns:
            self.missed_ticks += missed
            self.deadline_misses += missed
            self.counters.warn("missed_ticks", f"{missed} timer periods passed with no tick ({gap / 1e9:.2f} s since the "
                               f"last; {self.missed_ticks} so far): counted as deadline misses", now_ns)

    def tick(self, now_ns: int) -> TickResult:
        """Predict with the steps that end at ``now_ns - tick_delay_s`` (``now_ns``: the timer's scheduled time)."""
        with self._lock:
            return self._tick(int(now_ns))

    def _tick(self, now_ns: int) -> TickResult:
        start = time.perf_counter()
        cfg = self.config
        self._clock_jumped_back(now_ns, self._last_tick_ns, "timer")
        stale_ns = round(cfg.stale_timeout_s * 1e9)
        buf = self.buffers
        self._count_missed(now_ns, stale_ns)
        nominal_ns = now_ns - self._delay_ns
        slots = np.flatnonzero(buf.in_use)
        slots = slots[np.lexsort((buf.ns_index[slots], buf.ids[slots]))]
        stamp_ns, shift = self._t0_shifts(slots, nominal_ns)
        stale = np.zeros(buf.capacity, dtype=bool)
        stale[slots] = stamp_ns - shift * self.step_ns - buf.last_stamp[slots] >= stale_ns
        if self._last_tick_ns is not None and now_ns - self._last_tick_ns > stale_ns:
            self._silence_warned = True  # this warning explains the silence too
            self.log(logging.WARNING, f"no tick for {(now_ns - self._last_tick_ns) / 1e9:.1f} s (clock jumped forward or the node "
                     f"stalled): {int(stale.sum())} tracks unseen for stale_timeout_s = {cfg.stale_timeout_s} s are forgotten")
        elif self._last_receive_ns is not None and now_ns - self._last_receive_ns > stale_ns and not self._silence_warned:
            self._silence_warned = True
            self.log(logging.WARNING, f"no tracks message for {(now_ns - self._last_receive_ns) / 1e9:.1f} s: tracks are forgotten "
                     "after stale_timeout_s; predicting again when tracks arrive")
        self._last_tick_ns = now_ns
        self._last_anchor_ns = stamp_ns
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
        nodes = self._usable_obstacle_nodes(stamp_ns)
        model_in, predict = self._model_input(history, buf.first_stamp[slots], now_ns)
        groups = self._scene_groups(history[:, model_in], shift[model_in])
        buffers_s = time.perf_counter() - start
        pred = self._predict_groups(history, model_in, predict, groups, nodes)
        pred.paths = _align(pred.paths, shift)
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
        self._check_duplicate_ids(np.concatenate([ids, fb_ids]), now_ns)
        published = np.unique(np.concatenate([ids, fb_ids]))
        withdrawn = np.setdiff1d(self._published_ids, published)
        self._published_ids = published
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
            withdrawn_ids=withdrawn,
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
        """Which of the ``S`` window tracks enter the model (``[S']`` indices, input order) and which of those
        are predicted (``[S']`` bool): at most ``max_predicted_tracks``, those meeting the condition first, most
        observed steps first, then the longest known."""
        cap = self.config.max_predicted_tracks
        cond = prediction_condition(history)
        n = len(cond)
        if n <= cap:
            return np.arange(n), cond
        seen = observed_mask(history).sum(axis=0)
        order = np.lexsort((np.arange(n), first_stamp, -seen, ~cond))
        chosen = np.sort(order[:cap])
        over = int(cond.sum()) - int(cond[chosen].sum())
        self.reject("over_max_predicted", over, f"more than max_predicted_tracks = {cap} tracks meet the condition: "
                    "the rest get fallback paths", now_ns)
        return chosen, cond[chosen]

    def _scene_groups(self, history: np.ndarray, shift: np.ndarray) -> np.ndarray:
        """``[S']`` scene of each model track: spatial groups (``scene_split_m``), never mixing different t0s."""
        groups = np.zeros(history.shape[1], dtype=np.int64)
        if not history.shape[1]:
            return groups
        last = last_observed(history)[0]
        offset = 0
        for d in np.unique(shift).tolist():
            cols = np.flatnonzero(shift == d)
            labels = spatial_groups(last[cols], self.config.scene_split_m)
            groups[cols] = labels + offset
            offset += int(labels.max()) + 1
        return groups

    def _fallback_tracks(self, history: np.ndarray, predicted: np.ndarray, last_stamp: np.ndarray, now_ns: int) -> np.ndarray:
        """``[S]`` bool: the window tracks that get a fallback path: those not predicted, at most
        ``max_predicted_tracks`` (seen at the most steps first, then the most recently seen); the rest counted."""
        if not self.config.publish_fallback:
            return np.zeros(len(predicted), dtype=bool)
        fb = ~predicted
        cap = self.config.max_predicted_tracks
        if fb.sum() <= cap:
            return fb
        cand = np.flatnonzero(fb)
        seen = observed_mask(history[:, cand]).sum(axis=0)
        keep = cand[np.lexsort((cand, -last_stamp[cand], -seen))[:cap]]
        self.reject("over_max_fallback", len(cand) - cap, f"more than max_predicted_tracks = {cap} tracks need a fallback "
                    "path: those seen least are left out", now_ns)
        out = np.zeros(len(predicted), dtype=bool)
        out[keep] = True
        return out

    def _predict_groups(self, history: np.ndarray, model_in: np.ndarray, predict: np.ndarray, groups: np.ndarray,
                        nodes: ObstacleNodes | None) -> Prediction:
        """Predict the ``model_in`` tracks of ``history [T, S, 2]``, each spatial group as its own scene; the
        result covers all ``S`` tracks (NaN and not predicted outside ``model_in``)."""
        s = history.shape[1]
        kk, t_pred = self.predictor.num_modes, self.predictor.config.model.t_pred
        paths = np.full((kk, t_pred, s, 2), np.nan)
        probs = np.full((kk, s), np.nan)
        predicted = np.zeros(s, dtype=bool)
        self.predictor.timings = {}
        scenes = [np.flatnonzero(groups == g) for g in range(int(groups.max()) + 1)] if len(groups) else []
        scenes = [members for members in scenes if predict[members].any()]
        if not scenes:
            return Prediction(paths, predicted, np.zeros((0, 2)), None, probs)
        use = nodes is not None
        outs = self.predictor.predict_many([history[:, model_in[m]] for m in scenes], [nodes] * len(scenes),
                                           [predict[m] for m in scenes], use_obstacles=use)
        for members, out in zip(scenes, outs):
            cols = model_in[members]
            paths[:, :, cols] = out.paths
            probs[:, cols] = out.probabilities
            predicted[cols] = out.predicted
        obstacles = np.concatenate([out.obstacles for out in outs]) if outs else np.zeros((0, 2))
        return Prediction(paths, predicted, obstacles, None, probs)

    def _usable_obstacle_nodes(self, stamp_ns: int) -> ObstacleNodes | None:
        self._map_problem = ""
        if not self.config.use_obstacles:
            return None
        if self.obstacle_nodes is None or self.map is None:
            self.say_once("no_map", logging.INFO, "no map received yet: predicting with the first pass only (no obstacle nodes)")
            return None
        frame, target = self.map.frame_id, self.config.global_frame
        if frame == target or not frame:
            self.obstacle_nodes.transform = None
            return self.obstacle_nodes
        tf, reason = self._transform_to_global(frame, stamp_ns)
        if tf is None:
            how = "no tf2 in this process" if reason == "frame_not_global" else "no transform at the tick's stamp"
            self._map_problem = f"map in '{frame}', global_frame is '{target}' ({how}; not used)"
            self.reject(f"map_{reason}", 1, self._map_problem, stamp_ns)
            return None
        self.obstacle_nodes.transform = tf
        return self.obstacle_nodes

    def _check_duplicate_ids(self, ids: np.ndarray, now_ns: int) -> None:
        _, counts = np.unique(ids, return_counts=True)
        dup = int((counts - 1).sum())
        self.reject("duplicate_output_id", dup, "tracks of different namespaces share an id; set track_namespaces", now_ns)

    # --- health -----------------------------------------------------------------

    def health(self) -> Health:
        """Figures for /diagnostics; ``problems`` explains what went wrong since the previous call."""
        with self._lock:
            return self._health()

    def _health(self) -> Health:
        cfg = self.config
        lat = np.asarray(self.latencies) * 1e3
        lags = np.asarray(self.lags_ms)
        last = self.last_result
        n_pred = len(last.ids) if last else 0
        n_fb = len(last.fallback_ids) if last else 0
        if not cfg.use_obstacles:
            map_state = "disabled"
        elif self.map is None:
            map_state = "none yet (first pass only)"
        else:
            shape = self.map.occupied.shape
            map_state = self._map_problem or f"{shape[1]}x{shape[0]} in '{self.map.frame_id}'" + (
                f" (used in '{cfg.global_frame}')" if self.map.frame_id != cfg.global_frame else "")
        problems = []
        lag_p50 = float(np.median(lags)) if len(lags) else math.nan
        if len(lags) and lag_p50 > cfg.max_latency_s * 1e3:
            problems.append(f"tracker stamps lag the clock by {lag_p50 / 1e3:.2f} s, more than max_latency_s = "
                            f"{cfg.max_latency_s} s: their detections are dropped (stamp_too_late)")
        grown = {k: v - self._reported_dropped.get(k, 0) for k, v in self.dropped.items()}
        problems += [f"{_EXPLAINED[k]} ({n} since the last report)" for k, n in grown.items() if k in _EXPLAINED and n > 0]
        if self._map_problem:
            problems.append(self._map_problem)
        self._reported_dropped = dict(self.dropped)
        return Health(
            tracks_held=len(self.buffers),
            tracks_predicted=n_pred,
            tracks_waiting=(len(last.scene_ids) - n_pred) if last else 0,
            obstacle_nodes=len(last.obstacles) if last else 0,
            latency_p50_ms=float(np.percentile(lat, 50)) if len(lat) else math.nan,
            latency_p99_ms=float(np.percentile(lat, 99)) if len(lat) else math.nan,
            deadline_misses=self.deadline_misses,
            ticks=self.ticks,
            map_state=map_state,
            dropped=dict(sorted(self.dropped.items())),
            skipped=dict(sorted(self.skipped.items())),
            tracks_fallback=n_fb,
            input_lag_ms=lag_p50,
            missed_ticks=self.missed_ticks,
            scene_groups=last.scene_groups if last else 0,
            global_frame=cfg.global_frame,
            ranked=bool(getattr(self.predictor, "ranked", False)),
            guess_first=getattr(self.predictor, "lead", None) is not None,
            problems=problems,
        )
