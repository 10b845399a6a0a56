"""Training samples: windows -> augmented, ordered scene graphs.

Augmentation (each switchable, measured in docs/results): a random rotation
about the scene, a random mirror, and extra random history gaps (each history
observation dropped with probability ``gap_prob``) so the model sees gaps in
the middle of histories, which ETH/UCY's ``p`` condition hardly has (its gaps
are people entering view).

Obstacle nodes during training: the second pass's input is approximated by
the obstacle cells within ``od`` of the CVM-3 fan of each predicted track, not
of a first network pass: one forward per batch instead of two on a 2-core CPU,
and the fan covers the same region a first pass predicts into.
"""

from __future__ import annotations

import numpy as np

from stgnit_ros.config import ObstacleConfig, OrderingConfig
from stgnit_ros.core.baselines import cvm_fan
from stgnit_ros.core.graph import SceneGraph
from stgnit_ros.core.history import observed_mask, prediction_condition
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.predictor import prepare_scene
from stgnit_ros.data.eth_ucy import Window

#: Fan angle used to place training-time obstacle nodes (radians, about 15 degrees).
PROXY_FAN_ANGLE = 0.26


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


def _rotate(points: np.ndarray, angle: float, flip: bool) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    x, y = points[..., 0], points[..., 1]
    if flip:
        x = -x
    return np.stack([c * x - s * y, s * x + c * y], axis=-1)


class TrainingSamples:
    """Indexable training set of :class:`SceneGraph` samples with augmentation."""

    def __init__(
        self,
        windows: list[Window],
        ordering: OrderingConfig,
        obstacles: ObstacleConfig,
        rotate: bool = False,
        flip: bool = False,
        gap_prob: float = 0.0,
        seed: int = 0,
    ) -> None:
        self.windows = windows
        self.ordering = ordering
        self.obstacle_cache = ObstacleCache(obstacles)
        self.rotate = rotate
        self.flip = flip
        self.gap_prob = gap_prob
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return len(self.windows)

    def _with_gaps(self, w: Window) -> tuple[np.ndarray, np.ndarray]:
        hist, predict = w.history, w.predict
        if self.gap_prob <= 0:
            return hist, predict
        drop = self.rng.random(hist.shape[:2]) < self.gap_prob
        gapped = hist.copy()
        gapped[drop] = np.nan
        keep = observed_mask(gapped).any(axis=0)
        new_pred = prediction_condition(gapped) & keep
        scored = new_pred & observed_mask(w.future).all(axis=0)
        if not scored.any():
            return hist, predict
        return gapped, new_pred

    def __getitem__(self, i: int) -> SceneGraph:
        w = self.windows[i]
        hist, predict = self._with_gaps(w)
        future = w.future
        obst = None
        nodes = self.obstacle_cache.get(w.grid)
        if nodes is not None and predict.any():
            fan = cvm_fan(hist[:, predict], PROXY_FAN_ANGLE, future.shape[0])
            obst = nodes.select(fan.reshape(-1, 2))
        if self.rotate or self.flip:
            angle = self.rng.uniform(0, 2 * np.pi) if self.rotate else 0.0
            flip = bool(self.flip and self.rng.random() < 0.5)
            hist = _rotate(hist, angle, flip)
            future = _rotate(future, angle, flip)
            if obst is not None:
                obst = _rotate(obst, angle, flip)
        keep = observed_mask(hist).any(axis=0)
        scene, _ = prepare_scene(hist[:, keep], predict[keep], self.ordering, obst, future[:, keep])
        return scene
