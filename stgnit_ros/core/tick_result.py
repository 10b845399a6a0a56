"""What one tick of the service returns: :class:`TickResult` (the predictions, the scene, the fallbacks)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stgnit_ros.config import T_PRED
from stgnit_ros.core.tracks import TrackKey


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
        withdrawn_ids: ``[W]`` source ids of the tracks published at the previous tick (as model or fallback paths)
            and not now; withdrawn_namespaces: ``[W]`` their namespaces; withdrawn_output_ids: ``[W]`` their output ids.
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
        output_ids: ``[P]`` output ids of the predicted tracks; fallback_output_ids: ``[F]`` of the fallbacks: one per
            track lifetime, unique among the tracks held, not reused within the prediction horizon and the markers'
            lifetime (``core/output_ids.py``); ``ids`` / ``namespaces`` are the tracks' source (tracker) identity.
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
    output_ids: np.ndarray | None = None
    fallback_output_ids: np.ndarray | None = None
    withdrawn_namespaces: np.ndarray | None = None
    withdrawn_output_ids: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.output_ids is None:  # built by hand (tests, tools): the source ids serve as output ids
            self.output_ids = np.asarray(self.ids, dtype=np.int64).copy()
        if self.fallback_output_ids is None:
            self.fallback_output_ids = np.asarray(self.fallback_ids, dtype=np.int64).copy()
        if self.withdrawn_output_ids is None:
            self.withdrawn_output_ids = np.asarray(self.withdrawn_ids, dtype=np.int64).copy()
        if self.withdrawn_namespaces is None:
            ns = self.namespaces[0] if len(self.namespaces) else ""
            self.withdrawn_namespaces = np.full(len(self.withdrawn_ids), ns, dtype=object)
        if self.probabilities is None:
            k, _, p, _ = self.paths.shape
            self.probabilities = np.full((k, p), 1.0 / max(k, 1))

    @property
    def keys(self) -> list[TrackKey]:
        """``[P]`` keys ``(namespace, id)`` of the predicted tracks."""
        return list(zip(self.namespaces.tolist(), self.ids.tolist()))
