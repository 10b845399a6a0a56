"""Training samples: windows -> cached scene graphs, two-pass batches, augmentation.

Scene graphs are built once per window and cached, and the
augmentation (a random rotation about the scene origin, a random mirror and
optionally a random scale of the whole scene, ``train.augment_scale``) is
applied to the collated batch, vectorised over the scenes
(:func:`augment_batch`). The node order stays that of the unrotated scene: the
DBSCAN clusters (who sits next to whom) do not change under rotation, only the
sequence in which the clusters are laid out (by x, then y) would. Optional extra history gaps (``gap_prob``: each
observation dropped with that probability) make the graph random, so those
samples are rebuilt each time and not cached; so are those with history jitter
(``jitter``: Gaussian noise of that standard deviation, metres, on every observed
history position, futures untouched, so the network learns to smooth a tracker's noise).

Obstacle nodes during training are chosen as at inference: the model's own
first pass (no gradient) predicts every scene with a map; occupied cells within
``obstacle_distance`` of its paths become the obstacle nodes of the second pass, which is the
pass trained (:func:`two_pass_scenes`). Scenes without a map, or whose first
pass comes near no obstacle, train on their first pass as they run.
"""

from __future__ import annotations

import numpy as np
import torch

from stgnit_ros.config import ObstacleConfig, OrderingConfig
from stgnit_ros.core.graph import GraphBatch, SceneGraph, collate
from stgnit_ros.core.history import observed_mask, prediction_condition
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.predictor import prepare_scene
from stgnit_ros.core.smoothing import smooth_history
from stgnit_ros.data.eth_ucy import Window


class ObstacleCache:
    """One :class:`ObstacleNodes` per grid (grids are converted once)."""

    def __init__(self, config: ObstacleConfig) -> None:
        self.config = config
        self._nodes: dict[int, ObstacleNodes] = {}

    def get(self, grid: object | None) -> ObstacleNodes | None:
        if grid is None or not self.config.enabled:
            return None
        key = id(grid)
        if key not in self._nodes:
            self._nodes[key] = ObstacleNodes(grid, self.config)
        return self._nodes[key]


class TrainingSamples:
    """Indexable set of first-pass :class:`SceneGraph` samples (cached) with their windows' maps."""

    def __init__(
        self,
        windows: list[Window],
        ordering: OrderingConfig,
        obstacles: ObstacleConfig,
        gap_prob: float = 0.0,
        seed: int = 0,
        jitter: float = 0.0,
        smoothing: tuple[float, float] | None = None,
    ) -> None:
        """``smoothing``: ``(accel, deadband)`` of :func:`core.smoothing.smooth_history`, applied to each history after
        the gaps and jitter (as the predictor does with ``ModelConfig.smooth_history``); None: histories as they are."""
        self.windows = windows
        self.smoothing = smoothing
        self.ordering = ordering
        self.obstacle_cache = ObstacleCache(obstacles)
        self.gap_prob = gap_prob
        self.jitter = jitter
        self.seed = seed
        #: Gaps and jitter are drawn from ``(seed, epoch, window index)`` (:meth:`set_epoch`): the same draws whichever
        #: process of a data-parallel run builds a window, and in whatever order.
        self.epoch = 0
        self._cache: dict[int, tuple[SceneGraph, np.ndarray, np.ndarray, np.ndarray]] = {}

    def __len__(self) -> int:
        return len(self.windows)

    def set_epoch(self, epoch: int) -> None:
        """New gap and jitter draws for every window (call once per epoch: each window is built once an epoch)."""
        self.epoch = int(epoch)

    def _with_gaps(self, w: Window, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        hist, predict = w.history, w.predict
        if self.gap_prob <= 0:
            return hist, predict
        drop = rng.random(hist.shape[:2]) < self.gap_prob
        gapped = hist.copy()
        gapped[drop] = np.nan
        keep = observed_mask(gapped).any(axis=0)
        new_pred = prediction_condition(gapped) & keep
        scored = new_pred & observed_mask(w.future).all(axis=0)
        if not scored.any():
            return hist, predict
        return gapped, new_pred

    def inputs(self, i: int) -> tuple[SceneGraph, np.ndarray, np.ndarray, np.ndarray]:
        """``(first-pass scene, history [T, N', 2], predict [N'], future [T_pred, N', 2])`` of window ``i``
        (world coordinates, the tracks seen in the window only, input order)."""
        if i in self._cache:
            return self._cache[i]
        w = self.windows[i]
        rng = np.random.default_rng((self.seed, self.epoch, i))
        hist, predict = self._with_gaps(w, rng)
        if self.jitter > 0:
            hist = hist + rng.normal(0.0, self.jitter, hist.shape)  # NaN gaps stay NaN
        if self.smoothing is not None:
            hist = smooth_history(hist, *self.smoothing)
        keep = observed_mask(hist).any(axis=0)
        hist, predict, future = hist[:, keep], predict[keep], w.future[:, keep]
        scene, _ = prepare_scene(hist, predict, self.ordering, None, future)
        item = (scene, hist, predict, future)
        if self.gap_prob <= 0 and self.jitter <= 0:
            self._cache[i] = item
        return item

    def __getitem__(self, i: int) -> SceneGraph:
        return self.inputs(i)[0]

    def obstacle_nodes(self, i: int) -> ObstacleNodes | None:
        return self.obstacle_cache.get(self.windows[i].grid)

    def second_pass(
        self, i: int, item: tuple[SceneGraph, np.ndarray, np.ndarray, np.ndarray], first_paths: np.ndarray
    ) -> SceneGraph | None:
        """Window ``i``'s second-pass scene given its :meth:`inputs` ``item`` and the first-pass paths
        ``[K, T_pred, N, 2]`` (scene-relative, model order), or None when no obstacle cell is within ``obstacle_distance`` of them."""
        nodes = self.obstacle_nodes(i)
        scene, hist, predict, future = item
        if nodes is None or not scene.predict.any():
            return None
        points = (first_paths[:, :, scene.predict] + scene.origin).reshape(-1, 2)
        obst = nodes.select(points)
        if not len(obst):
            return None
        second, _ = prepare_scene(hist, predict, self.ordering, obst, future)
        return second


def two_pass_scenes(model: torch.nn.Module, samples: TrainingSamples, indices: list[int], device: str) -> list[SceneGraph]:
    """The scenes the network trains on for ``indices``: each window's second-pass scene (obstacle
    nodes from the model's own first pass, run here without gradient) where it has one, else its first pass."""
    items = [samples.inputs(i) for i in indices]
    scenes = [item[0] for item in items]
    with_map = [k for k, i in enumerate(indices) if samples.obstacle_nodes(i) is not None and scenes[k].predict.any()]
    if not with_map:
        return scenes
    was_training = model.training
    model.eval()
    with torch.no_grad():
        paths, _ = model(collate([scenes[k] for k in with_map]).to(device))
    model.train(was_training)
    paths = paths.cpu().numpy().astype(np.float64)  # [B', K, T_pred, N, 2]
    for row, k in enumerate(with_map):
        n = scenes[k].num_nodes
        second = samples.second_pass(indices[k], items[k], paths[row][:, :, :n])
        if second is not None:
            scenes[k] = second
    return scenes


def augment_batch(batch: GraphBatch, angles: np.ndarray, flips: np.ndarray, scales: np.ndarray | None = None) -> GraphBatch:
    """Rotate scene ``b`` of ``batch`` by ``angles[b]`` (radians) about its origin, after mirroring
    x when ``flips[b]`` and scaling by ``scales[b]`` (None: 1; walking speeds and the map alike):
    positions, velocities, last position/velocity and future alike. ``angles, flips, scales [B]``."""
    c = torch.as_tensor(np.cos(angles), dtype=batch.features.dtype)
    s = torch.as_tensor(np.sin(angles), dtype=batch.features.dtype)
    sign = torch.as_tensor(np.where(flips, -1.0, 1.0), dtype=batch.features.dtype)
    # Per scene 2x2 matrix scale * R @ diag(sign, 1): [B, 2, 2]
    rot = torch.stack([torch.stack([c * sign, -s], dim=-1), torch.stack([s * sign, c], dim=-1)], dim=-2)
    if scales is not None:
        rot = rot * torch.as_tensor(scales, dtype=batch.features.dtype)[:, None, None]

    def apply(v: torch.Tensor) -> torch.Tensor:
        """``v [B, ..., 2]`` -> rotated."""
        shape = v.shape
        flat = v.reshape(shape[0], -1, 2)
        return torch.einsum("bij,bnj->bni", rot, flat).reshape(shape)

    feats = torch.cat([apply(batch.features[..., :2]), apply(batch.features[..., 2:4])], dim=-1)
    motion = {}
    if batch.fit_position is not None:  # the fitted motion and frames turn with the scene; a mirror reverses turns
        unit = rot / torch.linalg.norm(rot[:, :, 0], dim=-1)[:, None, None]  # headings stay unit vectors

        def turn(v: torch.Tensor) -> torch.Tensor:
            return torch.einsum("bij,bnj->bni", unit, v)

        motion = {"fit_position": apply(batch.fit_position), "fit_velocity": apply(batch.fit_velocity), "heading": turn(batch.heading),
                  "fit_turn": batch.fit_turn * sign[:, None], "fit_lag": batch.fit_lag}
    return GraphBatch(
        features=feats,
        codes=batch.codes,
        node_mask=batch.node_mask,
        is_obstacle=batch.is_obstacle,
        predict=batch.predict,
        last_position=apply(batch.last_position),
        last_velocity=apply(batch.last_velocity),
        future=None if batch.future is None else apply(batch.future),
        future_mask=batch.future_mask,
        **motion,
    )
