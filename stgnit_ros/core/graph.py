"""Spatio-temporal graph: node/edge features, observation codes, batching.

Node feature at step t: ``[x, y, dx, dy]`` (positions relative to the scene
origin; an unobserved node has position 0 and velocity 0, and so has the
velocity of the step after it). Edge feature: ``V_i - V_j``, zeroed where the
edge code says a part is unobserved.

Observation codes (the paper's two tables), one 4-vector per node and step:

====================  ==============
node state at t       code ``No``
====================  ==============
observed now+before   ``[1, 1, 1, 1]``
observed now only     ``[1, 1, 0, 0]``
not observed now      ``[0, 0, 0, 0]``
====================  ==============

An edge's code ``Eo`` is the element-wise product of its two nodes' codes:
``[1,1,1,1]`` when both were observed now and before, ``[1,1,0,0]`` when both
are observed now but one of them not before, else 0.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from stgnit_ros.core.history import last_observed, zero_filled_velocities
from stgnit_ros.core.motion import fit_motion, headings

if TYPE_CHECKING:  # torch is imported where tensors are made (collate), not by the runtime path
    import torch


class ObservationCodes:
    """The paper's observation codes for nodes (``No``) and edges (``Eo``)."""

    NOW_AND_BEFORE = np.array([1.0, 1.0, 1.0, 1.0], dtype=np.float32)
    NOW_ONLY = np.array([1.0, 1.0, 0.0, 0.0], dtype=np.float32)
    NOT_NOW = np.zeros(4, dtype=np.float32)

    @staticmethod
    def nodes(observed: np.ndarray) -> np.ndarray:
        """Node codes ``[T, N, 4]`` from the observed mask ``[T, N]``.

        The first step has no "before": an observed node there is "now only".
        """
        obs = observed.astype(bool)
        before = np.zeros_like(obs)
        before[1:] = obs[:-1]
        codes = np.zeros(obs.shape + (4,), dtype=np.float32)
        codes[obs] = ObservationCodes.NOW_ONLY
        codes[obs & before] = ObservationCodes.NOW_AND_BEFORE
        return codes

    @staticmethod
    def edges(codes_i: torch.Tensor, codes_j: torch.Tensor) -> torch.Tensor:
        """Edge codes ``[..., 4]``: element-wise product of the two nodes' codes.

        Broadcasts: ``edges(no.unsqueeze(-2), no.unsqueeze(-3))`` gives the dense
        ``[..., N, N, 4]`` matrix.
        """
        return codes_i * codes_j


def edge_features(features_i: torch.Tensor, features_j: torch.Tensor, edge_codes: torch.Tensor) -> torch.Tensor:
    """Edge features ``[..., 4]``: ``V_i - V_j`` masked by the edge code (broadcasts)."""
    return (features_i - features_j) * edge_codes


@dataclass
class SceneGraph:
    """One scene ready for the network (numpy, nodes in model order).

    Attributes:
        features: ``[T, N, 4]`` node features ``[x, y, dx, dy]`` relative to ``origin``.
        codes: ``[T, N, 4]`` node observation codes.
        is_obstacle: ``[N]`` bool, static obstacle nodes.
        predict: ``[N]`` bool, nodes to predict (met the condition).
        last_position: ``[N, 2]`` position at t0 relative to ``origin`` (0 where unobserved).
        last_velocity: ``[N, 2]`` displacement per step between the last two observed
            positions (gap-aware, 0 for obstacles and single observations).
        origin: ``[2]`` world position subtracted from every coordinate.
        future: ``[T_pred, N, 2]`` relative ground truth (NaN where unknown) or None.
        fit_position: ``[N, 2]`` fitted t0 position (``core/motion.py``, the last ``MOTION_FIT_STEPS`` observed steps;
            an obstacle's own position), relative to ``origin``: the agent frame's origin and the anchors' start.
        fit_velocity: ``[N, 2]`` fitted displacement per step (0 for obstacles).
        fit_turn: ``[N]`` fitted turn rate (radians per step); fit_lag: ``[N]`` its lag (steps).
        heading: ``[N, 2]`` unit x axis of the node's frame: its fitted heading (a standing
            pedestrian's or an obstacle's: the direction from the scene origin to it).
    """

    features: np.ndarray
    codes: np.ndarray
    is_obstacle: np.ndarray
    predict: np.ndarray
    last_position: np.ndarray
    last_velocity: np.ndarray
    origin: np.ndarray
    future: np.ndarray | None = None
    fit_position: np.ndarray | None = None
    fit_velocity: np.ndarray | None = None
    fit_turn: np.ndarray | None = None
    fit_lag: np.ndarray | None = None
    heading: np.ndarray | None = None

    @property
    def num_nodes(self) -> int:
        return self.features.shape[1]


#: Observed steps (each track's most recent) that the fitted motion of the frames and anchors uses: on ETH/UCY a line
#: through the last 4 is better than one through all 8 (minADE_3 of its fan 0.45 against 0.54 m on hotel's validation
#: windows, 0.52 against 0.56 with 5 cm jitter; docs/results/diag/v3_screen.md).
MOTION_FIT_STEPS = 4


def scene_origin(history: np.ndarray) -> np.ndarray:
    """``[2]`` origin of a scene: mean t0 position of those observed at t0.

    Falls back to the mean of all observed positions, then to 0.
    """
    last = history[-1]
    ok = np.isfinite(last).all(axis=-1)
    if ok.any():
        return last[ok].mean(axis=0)
    flat = history.reshape(-1, 2)
    ok = np.isfinite(flat).all(axis=-1)
    return flat[ok].mean(axis=0) if ok.any() else np.zeros(2)


def build_scene(
    history: np.ndarray,
    predict: np.ndarray,
    obstacles: np.ndarray | None = None,
    future: np.ndarray | None = None,
    origin: np.ndarray | None = None,
) -> SceneGraph:
    """Assemble a :class:`SceneGraph` (nodes in the given order).

    Args:
        history: ``[T, N, 2]`` world positions, NaN = unobserved.
        predict: ``[N]`` bool, which pedestrians to predict.
        obstacles: ``[M, 2]`` world positions of static obstacle nodes, appended
            after the pedestrians (observed at every step, velocity 0).
        future: ``[T_pred, N, 2]`` world ground truth (NaN allowed).
        origin: ``[2]``; default :func:`scene_origin`.
    """
    history = np.asarray(history, dtype=np.float64)
    t_len = history.shape[0]
    if origin is None:
        origin = scene_origin(history)
    rel = history - origin
    if obstacles is not None and len(obstacles):
        obst = np.broadcast_to((np.asarray(obstacles, dtype=np.float64) - origin)[None], (t_len, len(obstacles), 2))
        rel = np.concatenate([rel, obst], axis=1)
        n_obs = len(obstacles)
    else:
        n_obs = 0
    pos, vel, obs = zero_filled_velocities(rel)
    features = np.concatenate([pos, vel], axis=-1).astype(np.float32)
    codes = ObservationCodes.nodes(obs)
    n_ped = history.shape[1]
    last_vel = np.zeros((n_ped + n_obs, 2), dtype=np.float32)
    last_vel[:n_ped] = last_observed(history)[1]
    is_obstacle = np.zeros(n_ped + n_obs, dtype=bool)
    is_obstacle[n_ped:] = True
    pred = np.zeros(n_ped + n_obs, dtype=bool)
    pred[:n_ped] = predict
    fit = fit_motion(rel[:, :n_ped], last_observed=MOTION_FIT_STEPS, turn=True)
    fit_pos = np.nan_to_num(np.concatenate([fit.position, rel[-1, n_ped:]], axis=0))
    fit_vel = np.concatenate([fit.velocity, np.zeros((n_obs, 2))], axis=0)
    fit.velocity = fit_vel
    heading = headings(fit, fallback=fit_pos)
    fut = None
    if future is not None:
        fut = np.full((future.shape[0], n_ped + n_obs, 2), np.nan, dtype=np.float32)
        fut[:, :n_ped] = future - origin
    return SceneGraph(
        features=features,
        codes=codes,
        is_obstacle=is_obstacle,
        predict=pred,
        last_position=pos[-1].astype(np.float32),
        last_velocity=last_vel,
        origin=np.asarray(origin, dtype=np.float64),
        future=fut,
        fit_position=fit_pos.astype(np.float32),
        fit_velocity=fit_vel.astype(np.float32),
        fit_turn=np.concatenate([fit.turn, np.zeros(n_obs)]).astype(np.float32),
        fit_lag=np.concatenate([fit.lag, np.zeros(n_obs)]).astype(np.float32),
        heading=heading.astype(np.float32),
    )


def permute_scene(scene: SceneGraph, order: np.ndarray) -> SceneGraph:
    """Reorder the nodes of ``scene`` so that new node ``k`` is old node ``order[k]``."""
    return SceneGraph(
        features=scene.features[:, order],
        codes=scene.codes[:, order],
        is_obstacle=scene.is_obstacle[order],
        predict=scene.predict[order],
        last_position=scene.last_position[order],
        last_velocity=scene.last_velocity[order],
        origin=scene.origin,
        future=None if scene.future is None else scene.future[:, order],
        **{k: None if getattr(scene, k) is None else getattr(scene, k)[order] for k in MOTION_FIELDS},
    )


#: The per-node fitted-motion fields of :class:`SceneGraph` and :class:`GraphBatch` (frame and anchors).
MOTION_FIELDS = ("fit_position", "fit_velocity", "fit_turn", "fit_lag", "heading")


@dataclass
class GraphBatch:
    """Scenes padded to a common node count: torch tensors (:func:`collate`), or numpy arrays
    (:func:`collate_arrays`, the runtime path, which imports no torch).

    Attributes:
        features: ``[B, T, N, 4]``; codes: ``[B, T, N, 4]``.
        node_mask: ``[B, N]`` bool, real nodes (False = padding).
        is_obstacle: ``[B, N]`` bool; predict: ``[B, N]`` bool.
        last_position: ``[B, N, 2]``; last_velocity: ``[B, N, 2]``.
        future: ``[B, T_pred, N, 2]`` (0 where unknown) and future_mask ``[B, N]``
            (complete ground truth and predicted), or None.
        fit_position, fit_velocity, heading: ``[B, N, 2]``; fit_turn, fit_lag: ``[B, N]``: the
            scenes' fitted motion (:class:`SceneGraph`; 0 for padding), or None.
    """

    features: torch.Tensor
    codes: torch.Tensor
    node_mask: torch.Tensor
    is_obstacle: torch.Tensor
    predict: torch.Tensor
    last_position: torch.Tensor
    last_velocity: torch.Tensor
    future: torch.Tensor | None = None
    future_mask: torch.Tensor | None = None
    fit_position: torch.Tensor | None = None
    fit_velocity: torch.Tensor | None = None
    fit_turn: torch.Tensor | None = None
    fit_lag: torch.Tensor | None = None
    heading: torch.Tensor | None = None

    def to(self, device: torch.device | str) -> GraphBatch:
        return GraphBatch(**{k: (None if v is None else v.to(device)) for k, v in self.__dict__.items()})

    def inputs(self) -> dict[str, Any]:
        """The network's inputs among the fields (every field but the training targets, None left out), by name:
        the one list the predictor, its backends and the ONNX export take the batch's inputs from."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in TARGET_FIELDS and getattr(self, f.name) is not None}


#: Fields of :class:`GraphBatch` that are training targets, not network inputs.
TARGET_FIELDS = ("future", "future_mask")
#: Fields of :class:`GraphBatch` shaped ``[B, T, N, ...]`` (node axis 2); every other input field is ``[B, N, ...]``.
TIME_FIELDS = ("features", "codes")


def node_axis(name: str) -> int:
    """The node axis of :class:`GraphBatch` field ``name``."""
    return 2 if name in TIME_FIELDS or name == "future" else 1


def batch_from_inputs(inputs: dict[str, Any]) -> GraphBatch:
    """A :class:`GraphBatch` of the named input arrays (:meth:`GraphBatch.inputs`), targets None."""
    return GraphBatch(**inputs)


def permute_nodes(batch: GraphBatch, perm: np.ndarray) -> GraphBatch:
    """Numpy ``batch`` with the nodes of scene ``b`` reordered: new node k = old ``perm[b, k]`` (``perm [B, N]``)."""
    out = {}
    for name, value in batch.inputs().items():
        ax = node_axis(name)
        idx = perm.reshape(perm.shape[:1] + (1,) * (ax - 1) + perm.shape[1:] + (1,) * (value.ndim - ax - 1))
        out[name] = np.take_along_axis(value, idx, axis=ax)
    return batch_from_inputs(out)


def node_rows(batch: GraphBatch, scene: np.ndarray, node: np.ndarray) -> GraphBatch:
    """Numpy ``batch``'s nodes ``(scene[r], node[r])`` as a batch of ``R`` one-node scenes (``[R, T, 1, ...]``,
    ``[R, 1, ...]``): what the per-node encoder needs for just those nodes."""
    out = {}
    for name, value in batch.inputs().items():
        if node_axis(name) == 2:
            out[name] = value[scene, :, node][:, :, None]
        else:
            out[name] = value[scene, node][:, None]
    return batch_from_inputs(out)


def collate(scenes: list[SceneGraph]) -> GraphBatch:
    """Pad scenes to the largest node count and stack them into a :class:`GraphBatch` of torch tensors."""
    import torch

    arrays = collate_arrays(scenes)
    return GraphBatch(**{k: None if v is None else torch.from_numpy(v) for k, v in arrays.__dict__.items()})


def collate_arrays(scenes: list[SceneGraph]) -> GraphBatch:
    """:func:`collate` with numpy arrays (no torch)."""
    b = len(scenes)
    t_len = scenes[0].features.shape[0]
    n_max = max(s.num_nodes for s in scenes)
    feats = np.zeros((b, t_len, n_max, 4), dtype=np.float32)
    codes = np.zeros((b, t_len, n_max, 4), dtype=np.float32)
    node_mask = np.zeros((b, n_max), dtype=bool)
    is_obst = np.zeros((b, n_max), dtype=bool)
    predict = np.zeros((b, n_max), dtype=bool)
    last = np.zeros((b, n_max, 2), dtype=np.float32)
    last_vel = np.zeros((b, n_max, 2), dtype=np.float32)
    has_future = all(s.future is not None for s in scenes)
    has_motion = all(s.fit_position is not None for s in scenes)
    motion = {k: np.zeros((b, n_max, 2) if k in ("fit_position", "fit_velocity", "heading") else (b, n_max), dtype=np.float32)
              for k in MOTION_FIELDS} if has_motion else {}
    if has_future:
        t_pred = scenes[0].future.shape[0]
        fut = np.zeros((b, t_pred, n_max, 2), dtype=np.float32)
        fut_mask = np.zeros((b, n_max), dtype=bool)
    for i, s in enumerate(scenes):
        n = s.num_nodes
        feats[i, :, :n] = s.features
        codes[i, :, :n] = s.codes
        node_mask[i, :n] = True
        is_obst[i, :n] = s.is_obstacle
        predict[i, :n] = s.predict
        last[i, :n] = s.last_position
        last_vel[i, :n] = s.last_velocity
        for key, arr in motion.items():
            arr[i, :n] = getattr(s, key)
        if has_future:
            complete = np.isfinite(s.future).all(axis=(0, 2))
            fut[i, :, :n] = np.nan_to_num(s.future)
            fut_mask[i, :n] = complete & s.predict
    return GraphBatch(
        features=feats,
        codes=codes,
        node_mask=node_mask,
        is_obstacle=is_obst,
        predict=predict,
        last_position=last,
        last_velocity=last_vel,
        future=fut if has_future else None,
        future_mask=fut_mask if has_future else None,
        **motion,
    )
