"""What every output of a tick reads from its :class:`~stgnit_ros.core.service.TickResult`: the published modes'
probabilities and the fallback tracks, with the ``source`` code each output carries (model, fallback constant
velocity, fallback stationary)."""

from __future__ import annotations

import numpy as np

from stgnit_ros.config import T_PRED
from stgnit_ros.core.service import TickResult

#: ``source`` field of ``predicted_points``.
SOURCE_MODEL = 0
SOURCE_FALLBACK_CV = 1
SOURCE_FALLBACK_STATIONARY = 2
_FALLBACK_SOURCE = {"cv": SOURCE_FALLBACK_CV, "stationary": SOURCE_FALLBACK_STATIONARY}


def mode_probabilities(result: TickResult) -> np.ndarray:
    """``[K, P]`` probability of each published mode of each predicted track (1/K where one is not finite)."""
    n_modes, _, n_tracks, _ = result.paths.shape
    prob = np.asarray(result.probabilities, dtype=np.float64)[:n_modes].reshape(n_modes, n_tracks)
    return np.where(np.isfinite(prob), prob, 1.0 / max(n_modes, 1))


def fallbacks(result: TickResult) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The fallback tracks of ``result``: ``(source ids [F], paths [T_PRED, F, 2], source [F] uint8, radius [F])``."""
    ids = np.asarray(result.fallback_ids, dtype=np.int64).reshape(-1)
    n = len(ids)
    paths = np.asarray(result.fallback_paths, dtype=np.float64).reshape(T_PRED, n, 2)
    source = np.array([_FALLBACK_SOURCE[str(k)] for k in np.asarray(result.fallback_kind).tolist()], dtype=np.uint8).reshape(n)
    radius = np.asarray(result.fallback_radius, dtype=np.float64).reshape(n)
    return ids, paths, source, radius

