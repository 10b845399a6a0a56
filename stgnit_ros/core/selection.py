"""Which tracks of a tick's window the model predicts, which get fallback paths, and which are predicted together.

At most ``max_predicted_tracks`` tracks enter the model per tick (those meeting the condition first, most observed
steps first, then the longest known); the rest get fallback paths (``over_max_predicted``), of which again at most
``max_predicted_tracks`` (``over_max_fallback``). Tracks farther than ``scene_split_m`` from every other are predicted
as separate scenes (``core/scenes.py``), and tracks at different t0s never share a scene; :func:`predict_groups`
predicts those scenes in one call.
"""

from __future__ import annotations

import numpy as np

from stgnit_ros.core.history import last_observed, observed_mask, prediction_condition
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.predictor import Prediction, TwoPassPredictor
from stgnit_ros.core.scenes import spatial_groups


def model_input(history: np.ndarray, first_stamp: np.ndarray, cap: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Which of the ``S`` window tracks of ``history [T_OBS, S, 2]`` enter the model (``[S']`` indices, input order),
    which of those are predicted (``[S']`` bool), and how many meeting the condition were left out (over ``cap``):
    at most ``cap``, those meeting the condition first, most observed steps first, then the longest known
    (``first_stamp [S]``)."""
    cond = prediction_condition(history)
    n = len(cond)
    if n <= cap:
        return np.arange(n), cond, 0
    seen = observed_mask(history).sum(axis=0)
    order = np.lexsort((np.arange(n), first_stamp, -seen, ~cond))
    chosen = np.sort(order[:cap])
    over = int(cond.sum()) - int(cond[chosen].sum())
    return chosen, cond[chosen], over


def scene_groups(history: np.ndarray, shift: np.ndarray, split_m: float) -> np.ndarray:
    """``[S']`` scene of each model track of ``history [T_OBS, S', 2]``: spatial groups (``split_m``), never mixing
    different t0s (``shift [S']`` steps)."""
    groups = np.zeros(history.shape[1], dtype=np.int64)
    if not history.shape[1]:
        return groups
    last = last_observed(history)[0]
    offset = 0
    for d in np.unique(shift).tolist():
        cols = np.flatnonzero(shift == d)
        labels = spatial_groups(last[cols], split_m)
        groups[cols] = labels + offset
        offset += int(labels.max()) + 1
    return groups


def fallback_tracks(history: np.ndarray, predicted: np.ndarray, last_stamp: np.ndarray, cap: int) -> tuple[np.ndarray, int]:
    """``([S] bool, left out)``: the window tracks that get a fallback path: those not ``predicted [S]``, at most
    ``cap`` (seen at the most steps first, then the most recently seen, ``last_stamp [S]``), and how many were left out."""
    fb = ~predicted
    if fb.sum() <= cap:
        return fb, 0
    cand = np.flatnonzero(fb)
    seen = observed_mask(history[:, cand]).sum(axis=0)
    keep = cand[np.lexsort((cand, -last_stamp[cand], -seen))[:cap]]
    out = np.zeros(len(predicted), dtype=bool)
    out[keep] = True
    return out, len(cand) - cap


def predict_groups(predictor: TwoPassPredictor, history: np.ndarray, model_in: np.ndarray, predict: np.ndarray,
                   groups: np.ndarray, nodes: ObstacleNodes | None) -> Prediction:
    """Predict the ``model_in [S']`` tracks of ``history [T, S, 2]`` (``predict [S']``: those meeting the condition),
    each scene of ``groups [S']`` on its own, in one batched call; the result covers all ``S`` tracks (NaN and not
    predicted outside ``model_in``). ``nodes``: the obstacle nodes (None: the first pass only)."""
    s = history.shape[1]
    kk, t_pred = predictor.num_modes, predictor.config.model.t_pred
    paths = np.full((kk, t_pred, s, 2), np.nan)
    probs = np.full((kk, s), np.nan)
    predicted = np.zeros(s, dtype=bool)
    predictor.timings = {}
    scenes = [np.flatnonzero(groups == g) for g in range(int(groups.max()) + 1)] if len(groups) else []
    scenes = [members for members in scenes if predict[members].any()]
    if not scenes:
        return Prediction(paths, predicted, np.zeros((0, 2)), None, probs)
    use = nodes is not None
    outs = predictor.predict_many([history[:, model_in[m]] for m in scenes], [nodes] * len(scenes),
                                  [predict[m] for m in scenes], use_obstacles=use)
    for members, out in zip(scenes, outs):
        cols = model_in[members]
        paths[:, :, cols] = out.paths
        probs[:, cols] = out.probabilities
        predicted[cols] = out.predicted
    obstacles = np.concatenate([out.obstacles for out in outs]) if outs else np.zeros((0, 2))
    return Prediction(paths, predicted, obstacles, None, probs)
