"""The constant-velocity baseline behind the prediction service (the benchmark's ``cvm`` model)."""

from __future__ import annotations

import time

import numpy as np

from stgnit_ros.config import T_PRED, ModelConfig, StgnitConfig
from stgnit_ros.core.baselines import cvm
from stgnit_ros.core.history import prediction_condition
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.predictor import Prediction


class CVMPredictor:
    """The constant-velocity baseline with :class:`TwoPassPredictor`'s interface (one mode, no passes)."""

    num_modes = 1

    def __init__(self) -> None:
        self.config = StgnitConfig(model=ModelConfig(num_modes=1))
        self.timings: dict[str, float] = {}

    def predict(self, history: np.ndarray, obstacle_nodes: ObstacleNodes | None = None, use_obstacles: bool = True) -> Prediction:
        """``history [T_obs, N, 2]`` -> :class:`Prediction` with ``[1, T_pred, N, 2]`` paths."""
        t = time.perf_counter()
        predicted = prediction_condition(history)
        paths = cvm(history, T_PRED)
        paths[:, :, ~predicted] = np.nan
        self.timings = {"pass1": time.perf_counter() - t}
        return Prediction(paths, predicted, np.zeros((0, 2)), paths)

    def predict_many(self, histories: list[np.ndarray], obstacle_nodes: list[ObstacleNodes | None] | None = None,
                     predicts: list[np.ndarray] | None = None, use_obstacles: bool = True) -> list[Prediction]:
        """Many scenes, as :meth:`TwoPassPredictor.predict_many` (``predicts [N_i]``: default the condition)."""
        t = time.perf_counter()
        out = []
        for k, history in enumerate(histories):
            predicted = prediction_condition(history) if predicts is None else np.asarray(predicts[k], dtype=bool)
            paths = cvm(history, T_PRED)
            paths[:, :, ~predicted] = np.nan
            out.append(Prediction(paths, predicted, np.zeros((0, 2)), paths))
        self.timings = {"pass1": time.perf_counter() - t}
        return out
