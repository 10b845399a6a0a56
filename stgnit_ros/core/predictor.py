"""The two-pass STGN-IT predictor: histories (+ optional grid) in, paths out.

Pass 1 predicts every track that meets the condition; occupied cells within
``od`` of any pass-1 point become static obstacle nodes; pass 2 predicts again
with them. Nodes are put in DBSCAN order for the network and the outputs are
returned in input order.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from stgnit_ros.config import OrderingConfig, StgnitConfig
from stgnit_ros.core.graph import SceneGraph, build_scene, collate, permute_scene
from stgnit_ros.core.history import last_observed, prediction_condition
from stgnit_ros.core.model import STGNIT
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.ordering import dbscan_order, inverse_permutation


def prepare_scene(
    history: np.ndarray,
    predict: np.ndarray,
    ordering: OrderingConfig,
    obstacles: np.ndarray | None = None,
    future: np.ndarray | None = None,
) -> tuple[SceneGraph, np.ndarray]:
    """Build the scene graph and put its nodes in DBSCAN order.

    Returns ``(scene in model order, order)``; node ``k`` of the scene is input
    node ``order[k]`` (pedestrians first, then obstacles, in the input).
    """
    scene = build_scene(history, predict, obstacles, future)
    last, vel = last_observed(history)
    if obstacles is not None and len(obstacles):
        last = np.concatenate([last, obstacles], axis=0)
        vel = np.concatenate([vel, np.zeros_like(obstacles)], axis=0)
    order = dbscan_order(last, vel, ordering)
    return permute_scene(scene, order), order


def save_checkpoint(path: Path | str, model: STGNIT, config: StgnitConfig, meta: dict | None = None) -> None:
    """Write a checkpoint that :meth:`TwoPassPredictor.load` reads."""
    torch.save({"config": config.to_dict(), "state_dict": model.state_dict(), "meta": meta or {}}, Path(path))


@dataclass
class Prediction:
    """Output of one scene.

    Attributes:
        paths: ``[K, T_pred, N, 2]`` world positions, input order; NaN for tracks
            not predicted.
        predicted: ``[N]`` bool, which tracks met the condition.
        obstacles: ``[M, 2]`` obstacle nodes used in pass 2 (empty if none).
        first_pass: ``[K, T_pred, N, 2]`` pass-1 paths (equal to ``paths`` when no
            obstacle node was used).
    """

    paths: np.ndarray
    predicted: np.ndarray
    obstacles: np.ndarray
    first_pass: np.ndarray | None = None


class TwoPassPredictor:
    """Runs STGN-IT in two passes over one or many scenes (batched)."""

    def __init__(self, model: STGNIT, config: StgnitConfig, device: str = "cpu") -> None:
        self.model = model.to(device).eval()
        self.config = config
        self.device = torch.device(device)

    @classmethod
    def load(cls, path: Path | str, device: str = "cpu") -> TwoPassPredictor:
        """Load a checkpoint written by ``stgnit-train`` (``{"config", "state_dict"}``)."""
        ckpt = torch.load(Path(path), map_location=device, weights_only=False)
        config = StgnitConfig.from_dict(ckpt["config"])
        model = STGNIT(config.model)
        model.load_state_dict(ckpt["state_dict"])
        return cls(model, config, device)

    @property
    def num_modes(self) -> int:
        return self.config.model.num_modes

    def _forward(
        self,
        histories: list[np.ndarray],
        predicts: list[np.ndarray],
        obstacles: list[np.ndarray | None],
    ) -> list[np.ndarray]:
        """One batched pass: ``[K, T_pred, N, 2]`` world paths per scene (input order)."""
        prepared = [prepare_scene(h, p, self.config.ordering, o) for h, p, o in zip(histories, predicts, obstacles)]
        batch = collate([s for s, _ in prepared]).to(self.device)
        with torch.no_grad():
            out = self.model(batch).cpu().numpy().astype(np.float64)
        results = []
        for i, (scene, order) in enumerate(prepared):
            n_ped = histories[i].shape[1]
            inv = inverse_permutation(order)[:n_ped]
            paths = out[i][:, :, inv] + scene.origin
            paths[:, :, ~predicts[i]] = np.nan
            results.append(paths)
        return results

    def predict_many(
        self,
        histories: list[np.ndarray],
        obstacle_nodes: list[ObstacleNodes | None] | None = None,
        predicts: list[np.ndarray] | None = None,
        use_obstacles: bool = True,
        batch_size: int = 64,
    ) -> list[Prediction]:
        """Predict many scenes.

        Args:
            histories: each ``[T_obs, N_i, 2]`` with NaN gaps.
            obstacle_nodes: per scene an :class:`ObstacleNodes` (grid) or None.
            predicts: per scene ``[N_i]`` bool; default: the prediction condition.
            use_obstacles: False = first pass only.
        """
        n = len(histories)
        obstacle_nodes = obstacle_nodes or [None] * n
        if predicts is None:
            predicts = [prediction_condition(h) for h in histories]
        results: list[Prediction] = []
        for lo in range(0, n, batch_size):
            hs = histories[lo : lo + batch_size]
            ps = predicts[lo : lo + batch_size]
            gs = obstacle_nodes[lo : lo + batch_size]
            first = self._forward(hs, ps, [None] * len(hs))
            chosen = [np.zeros((0, 2))] * len(hs)
            if use_obstacles and self.config.obstacles.enabled:
                chosen = [
                    g.select(f[:, :, p].reshape(-1, 2)) if g is not None and p.any() else np.zeros((0, 2)) for g, f, p in zip(gs, first, ps)
                ]
            second_idx = [i for i, c in enumerate(chosen) if len(c)]
            final = list(first)
            if second_idx:
                again = self._forward([hs[i] for i in second_idx], [ps[i] for i in second_idx], [chosen[i] for i in second_idx])
                for i, paths in zip(second_idx, again):
                    final[i] = paths
            results.extend(Prediction(f, p, c, a) for f, p, c, a in zip(final, ps, chosen, first))
        return results

    def predict(
        self,
        history: np.ndarray,
        obstacle_nodes: ObstacleNodes | None = None,
        use_obstacles: bool = True,
    ) -> Prediction:
        """One scene: ``history [T_obs, N, 2]`` -> :class:`Prediction` (input order)."""
        history = np.asarray(history, dtype=np.float64)
        if history.ndim != 3 or history.shape[-1] != 2 or history.shape[0] != self.config.model.t_obs:
            raise ValueError(f"history must be [{self.config.model.t_obs}, N, 2], got {history.shape}")
        n = history.shape[1]
        predicted = prediction_condition(history)
        if n == 0 or not predicted.any():
            paths = np.full((self.num_modes, self.config.model.t_pred, n, 2), np.nan)
            return Prediction(paths, predicted, np.zeros((0, 2)), paths)
        return self.predict_many([history], [obstacle_nodes], [predicted], use_obstacles)[0]
