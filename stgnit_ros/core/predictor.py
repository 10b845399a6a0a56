"""The two-pass STGN-IT predictor: histories (+ optional grid) in, paths out.

Pass 1 predicts every track that meets the condition; occupied cells within
``obstacle_distance`` of any pass-1 point become static obstacle nodes; pass 2 predicts again
with them. With ``ObstacleConfig.stop_at_obstacles`` (default), pass-2 paths
then stop before the first occupied cell they would enter (``core/stopping.py``).
Nodes are put in DBSCAN order for the network and the outputs are returned in
input order.

Pass 2 reuses pass 1's work (exactly: same outputs as computing it again, to
float rounding). The scene origin depends on the histories only, so every
pedestrian has the same features in both passes; ``GRU_vf`` runs per node and
``GRU_af`` per pair of nodes, so the pedestrians' node embeddings and every
pedestrian-pedestrian edge embedding of pass 1 are those of pass 2. Only the
obstacle nodes and the pedestrian-obstacle edges are new (the scene graph too: pass 2 appends the obstacle
nodes to pass 1's, :func:`with_obstacle_nodes`); the ST-GCN, TECN and
decoder (cheap, and they see the new DBSCAN order) run again. The encoders run
in input order; the nodes are put in DBSCAN order only for the decoder.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from stgnit_ros.config import OrderingConfig, StgnitConfig
from stgnit_ros.core.graph import (
    MOTION_FIELDS,
    GraphBatch,
    SceneGraph,
    build_scene,
    collate_arrays,
    node_rows,
    permute_nodes,
    permute_scene,
)
from stgnit_ros.core.history import last_observed, prediction_condition
from stgnit_ros.core.inference import Network, TorchNetwork, load_network
from stgnit_ros.core.neighbours import connected_pairs, neighbour_slots
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.ordering import dbscan_order
from stgnit_ros.core.smoothing import smooth_history
from stgnit_ros.core.stopping import stop_at_obstacles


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
    order = scene_order(history, ordering, obstacles)
    return permute_scene(scene, order), order


def scene_order(history: np.ndarray, ordering: OrderingConfig, obstacles: np.ndarray | None = None) -> np.ndarray:
    """``[N + M]`` DBSCAN order of the pedestrians of ``history [T, N, 2]`` and the obstacles ``[M, 2]``.

    A pedestrian never observed in the history (no position at all) is placed at the mean last position.
    """
    last, vel = last_observed(history)
    unseen = ~np.isfinite(last).all(axis=1)
    if unseen.any():
        last[unseen] = last[~unseen].mean(axis=0) if (~unseen).any() else 0.0
    if obstacles is not None and len(obstacles):
        last = np.concatenate([last, obstacles], axis=0)
        vel = np.concatenate([vel, np.zeros_like(obstacles)], axis=0)
    if not ordering.enabled and ordering.shuffle:
        return shuffled_order(last)
    return dbscan_order(last, vel, ordering)


def shuffled_order(points: np.ndarray) -> np.ndarray:
    """An arbitrary order of the nodes at ``points [N, 2]`` (the ablation "w/o clustering"):
    a permutation seeded by the scene itself, so the same scene always gets the same order."""
    seed = int(np.abs(np.nan_to_num(points)).sum() * 1000.0) % (2**32)
    return np.random.default_rng(seed).permutation(len(points))


def with_obstacle_nodes(scene: SceneGraph, obstacles: np.ndarray) -> SceneGraph:
    """``scene`` (pedestrians only, as :func:`build_scene` made it) with the static obstacle nodes ``obstacles [M, 2]``
    (world) appended: equal, field by field, to ``build_scene`` of the same history and predict with ``obstacles``
    (every node's fields are its own: the scene origin depends on the pedestrians only), without computing the
    pedestrians' fields again."""
    t_len = scene.features.shape[0]
    extra = build_scene(np.zeros((t_len, 0, 2)), np.zeros(0, dtype=bool), obstacles, origin=scene.origin)
    time_major = ("features", "codes")
    joined = {name: np.concatenate([getattr(scene, name), getattr(extra, name)], axis=1 if name in time_major else 0)
              for name in time_major + ("is_obstacle", "predict", "last_position", "last_velocity") + MOTION_FIELDS}
    return SceneGraph(origin=scene.origin, future=None, **joined)


@dataclass
class Encodings:
    """What the encoders computed for a batch of scenes (input node order), reusable by pass 2 (numpy).

    Attributes:
        nodes: ``[B, T, N, C]`` compensated node embeddings; hidden: ``[B, N, H]`` last ``GRU_vf`` states.
        pairs: ``[P, 3]`` (b, i, j) of the edges; edges: ``[P, T, C]`` their compensated embeddings.
    """

    nodes: np.ndarray
    hidden: np.ndarray
    pairs: np.ndarray
    edges: np.ndarray


def softmax(logits: np.ndarray, axis: int) -> np.ndarray:
    """Softmax of ``logits`` along ``axis`` (in their dtype)."""
    z = np.exp(logits - logits.max(axis=axis, keepdims=True))
    return z / z.sum(axis=axis, keepdims=True)


def rank_modes(paths: np.ndarray, probabilities: np.ndarray, lead: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Modes sorted by probability, most likely first, per track: ``[K, T, N, 2]``, ``[K, N]``
    -> the same, reordered. ``lead``: the mode put first whatever its probability (the single
    guess, ``ModelConfig.guess_mode``), the others following by probability. Tracks with NaN
    probabilities keep their order (after the lead); ties keep the model's order."""
    key = np.where(np.isfinite(probabilities), -probabilities, 0.0)
    if lead is not None:
        key[lead] = -2.0  # below every -probability
    order = np.argsort(key, axis=0, kind="stable")  # [K, N]
    return np.take_along_axis(paths, order[:, None, :, None], axis=0), np.take_along_axis(probabilities, order, axis=0)


def save_checkpoint(path: Path | str, model: Any, config: StgnitConfig, meta: dict | None = None) -> None:
    """Write a checkpoint (``model``: an ``STGNIT``) that :meth:`TwoPassPredictor.load` reads."""
    import torch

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
        probabilities: ``[K, N]`` probability of each mode (modes sorted by it,
            most likely first; they sum to 1 per predicted track; NaN for tracks
            not predicted). A model without a mode-scoring head gives 1/K each.
            A model with a single guess (``guess_mode``) puts that mode first
            whatever its probability, the others after it sorted.
    """

    paths: np.ndarray
    predicted: np.ndarray
    obstacles: np.ndarray
    first_pass: np.ndarray | None = None
    probabilities: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.probabilities is None:
            k, _, n, _ = self.paths.shape
            self.probabilities = np.where(self.predicted[None, :], 1.0 / k, np.nan) * np.ones((k, n))


def stopped(prediction: Prediction, history: np.ndarray, nodes: ObstacleNodes | None) -> Prediction:
    """``prediction`` with its paths stopped before the first occupied cell of ``nodes``' map
    (``core/stopping.py``); unchanged without a map or predicted track. The stop acts on each
    mode alone, so it commutes with the ranking of the modes. ``history``: ``[T_obs, N, 2]``."""
    if nodes is None or not prediction.predicted.any():
        return prediction
    paths, _ = stop_at_obstacles(prediction.paths, history[-1], nodes.grid, nodes.transform)
    return replace(prediction, paths=paths)


class TwoPassPredictor:
    """Runs STGN-IT in two passes over one or many scenes (batched).

    ``timings`` holds the seconds spent per stage by the last :meth:`predict_many`
    (``graph``: scene graphs and batches, ``dbscan``: node order, ``pass1`` /
    ``pass2``: the network, ``obstacles``: choosing obstacle nodes).
    ``config.model``'s ``edge_radius``, ``obstacle_edge_radius`` and
    ``edge_radius_min_pedestrians`` are the edge limits used (the service may
    override the checkpoint's values there; the network's own config is untouched).

    Everything but the network's three stages runs in numpy; the stages run on a
    :class:`core.inference.Network` (torch or ONNX Runtime, ``backend``).
    """

    def __init__(self, network: Network | Any, config: StgnitConfig, device: str = "cpu") -> None:
        """``network``: a :class:`core.inference.Network`, or an ``STGNIT`` module (run by torch on ``device``)."""
        self.network = TorchNetwork(network, device) if hasattr(network, "encode_batch_edges") else network
        self.config = config
        self.device = device
        self.timings: dict[str, float] = {}

    @classmethod
    def load(cls, path: Path | str, device: str = "cpu", backend: str = "torch", threads: int | None = None) -> TwoPassPredictor:
        """Load a checkpoint written by ``stgnit-train`` (``{"config", "state_dict"}``), run by ``backend``
        (``torch``: the checkpoint itself; ``onnxruntime``: its exported files beside it, no torch).
        ``threads``: the backend's CPU threads (None: torch's current setting; 1 for ONNX Runtime)."""
        if threads is None and backend == "torch":
            import torch

            threads = torch.get_num_threads()
        network, config = load_network(path, backend, device, threads or 1)
        return cls(network, config, device)

    @property
    def backend(self) -> str:
        """The backend that runs the network (``torch`` or ``onnxruntime``)."""
        return self.network.name

    @property
    def model(self) -> Any:
        """The ``STGNIT`` module (torch backend only)."""
        model = getattr(self.network, "model", None)
        if model is None:
            raise AttributeError(f"the {self.backend} backend has no torch module")
        return model

    @property
    def num_modes(self) -> int:
        return self.config.model.num_modes

    @property
    def lead(self) -> int | None:
        """The mode put first in the published paths (the single guess, ``guess_mode``), or None."""
        return self.config.model.guess_mode

    @property
    def ranked(self) -> bool:
        """True when the model scores its modes (probabilities are learned, not uniform)."""
        return bool(self.config.model.mode_head)

    def stops_at_obstacles(self, use_obstacles: bool = True) -> bool:
        """Whether :meth:`predict_many` ends the second pass with the stop layer (:func:`stopped`)."""
        obstacles = self.config.obstacles
        return use_obstacles and obstacles.enabled and obstacles.stop_at_obstacles

    def without_stop_layer(self) -> TwoPassPredictor:
        """The same network and settings without the stop layer: its paths are the network's own second pass."""
        return TwoPassPredictor(self.network, replace(self.config, obstacles=replace(self.config.obstacles, stop_at_obstacles=False)),
                                self.device)

    def network_histories(self, histories: list[np.ndarray]) -> list[np.ndarray]:
        """The histories ``[T_obs, N_i, 2]`` as both passes and the stop layer see them: smoothed with
        ``smooth_history`` (:func:`core.smoothing.smooth_history`), else as given."""
        mc = self.config.model
        if not mc.smooth_history:
            return histories
        return [smooth_history(h, mc.smooth_accel, mc.smooth_deadband) for h in histories]

    def _encode(self, batch: GraphBatch, reuse: tuple[Encodings, np.ndarray] | None) -> Encodings:
        """Encoders of one pass (input order). ``reuse = (pass-1 encodings, [B] pass-1 scene of each scene)``:
        the pedestrian nodes and pedestrian-pedestrian edges are taken from there, only the rest is computed.
        Only real nodes are encoded (padding stays 0)."""
        net = self.network
        b, t_len, n, _ = batch.features.shape
        cfg = self.config.model
        pairs = connected_pairs(batch.features, batch.codes, batch.node_mask, batch.is_obstacle, cfg.edge_radius,
                                cfg.obstacle_edge_radius, cfg.edge_radius_min_pedestrians, cfg.use_codes)
        if reuse is None:
            enc_b, enc_i = np.nonzero(batch.node_mask)
            new_pairs = pairs
        else:
            old, source = reuse
            enc_b, enc_i = np.nonzero(batch.node_mask & batch.is_obstacle)
            obst = batch.is_obstacle
            new_pairs = pairs[obst[pairs[:, 0], pairs[:, 1]] | obst[pairs[:, 0], pairs[:, 2]]]
        nodes = hidden = None
        if len(enc_b):
            x, h = net.encode_nodes(node_rows(batch, enc_b, enc_i))  # [R, T, 1, C], [R, 1, H]
            nodes = np.zeros((b, t_len, n, x.shape[-1]), dtype=x.dtype)
            hidden = np.zeros((b, n, h.shape[-1]), dtype=h.dtype)
            nodes[enc_b, :, enc_i] = x[:, :, 0]
            hidden[enc_b, enc_i] = h[:, 0]
        edges = net.encode_edges(batch, new_pairs) if len(new_pairs) else None
        if reuse is None:
            if edges is None:
                edges = np.zeros((0, t_len, nodes.shape[-1]), dtype=np.float32)
            return Encodings(nodes, hidden, pairs, edges)
        if nodes is None:
            nodes = np.zeros((b, t_len, n, old.nodes.shape[-1]), dtype=old.nodes.dtype)
            hidden = np.zeros((b, n, old.hidden.shape[-1]), dtype=old.hidden.dtype)
        ped_b, ped_i = np.nonzero(batch.node_mask & ~batch.is_obstacle)
        nodes[ped_b, :, ped_i] = old.nodes[source[ped_b], :, ped_i]
        hidden[ped_b, ped_i] = old.hidden[source[ped_b], ped_i]
        lookup = np.full(len(old.nodes), -1, dtype=np.int64)
        lookup[source] = np.arange(b)
        kept = lookup[old.pairs[:, 0]] >= 0
        old_pairs = old.pairs[kept].copy()
        old_pairs[:, 0] = lookup[old_pairs[:, 0]]
        parts = [old.edges[kept]] + ([edges] if edges is not None else [])
        return Encodings(nodes, hidden, np.concatenate([old_pairs, new_pairs]), np.concatenate(parts))

    def _pass(
        self,
        histories: list[np.ndarray],
        predicts: list[np.ndarray],
        obstacles: list[np.ndarray | None],
        stage: str,
        reuse: tuple[Encodings, np.ndarray] | None = None,
        base: list[SceneGraph] | None = None,
    ) -> tuple[list[tuple[np.ndarray, np.ndarray]], Encodings, list[SceneGraph]]:
        """One batched pass: per scene (input order) ``[K, T_pred, N, 2]`` world paths and ``[K, N]``
        mode probabilities (model order of the modes), the pass's encodings and its scene graphs (input order).
        ``base``: the pedestrians-only scenes of the same histories and predicts (pass 1's), which ``obstacles``
        are appended to (:func:`with_obstacle_nodes`) instead of building each scene again."""
        tm = self.timings
        t = time.perf_counter()
        if base is None:
            scenes = [build_scene(h, p, o) for h, p, o in zip(histories, predicts, obstacles)]
        else:
            scenes = [with_obstacle_nodes(sc, o) for sc, o in zip(base, obstacles)]
        batch = collate_arrays(scenes)
        t1 = time.perf_counter()
        orders = [scene_order(h, self.config.ordering, o) for h, o in zip(histories, obstacles)]
        t2 = time.perf_counter()
        n_max = batch.node_mask.shape[1]
        perm = np.tile(np.arange(n_max), (len(scenes), 1))
        for k, order in enumerate(orders):
            perm[k, : len(order)] = order
        inv = np.argsort(perm, axis=1)
        t3 = time.perf_counter()
        enc = self._encode(batch, reuse)
        ordered = permute_nodes(batch, perm)
        pairs = enc.pairs
        pairs_m = np.stack([pairs[:, 0], inv[pairs[:, 0], pairs[:, 1]], inv[pairs[:, 0], pairs[:, 2]]], axis=1)
        nodes_m = np.take_along_axis(enc.nodes, perm[:, None, :, None], axis=2)
        hidden_m = np.take_along_axis(enc.hidden, perm[:, :, None], axis=1)
        neighbours = neighbour_slots(pairs_m, *ordered.node_mask.shape)
        out, logits = self.network.decode(ordered, nodes_m, hidden_m, enc.edges, neighbours, ordered.predict & ordered.node_mask)
        out = out.astype(np.float64)  # [B, K, T_pred, N, 2], model order
        probs = softmax(logits, axis=1).astype(np.float64)  # [B, K, N]
        t4 = time.perf_counter()
        results = []
        for k, scene in enumerate(scenes):
            n_ped = histories[k].shape[1]
            paths = out[k][:, :, inv[k, :n_ped]] + scene.origin
            prob = probs[k][:, inv[k, :n_ped]]
            paths[:, :, ~predicts[k]] = np.nan
            prob[:, ~predicts[k]] = np.nan
            results.append((paths, prob))
        t5 = time.perf_counter()
        tm["graph"] += (t1 - t) + (t3 - t2) + (t5 - t4)
        tm["dbscan"] += t2 - t1
        tm[stage] += t4 - t3
        return results, enc, scenes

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
        self.timings = defaultdict(float)
        obstacle_nodes = obstacle_nodes or [None] * n
        if predicts is None:
            predicts = [prediction_condition(h) for h in histories]
        histories = self.network_histories(histories)
        results: list[Prediction] = []
        for lo in range(0, n, batch_size):
            hs = histories[lo : lo + batch_size]
            ps = predicts[lo : lo + batch_size]
            gs = obstacle_nodes[lo : lo + batch_size]
            first, enc, first_scenes = self._pass(hs, ps, [None] * len(hs), "pass1")
            chosen = [np.zeros((0, 2))] * len(hs)
            t = time.perf_counter()
            if use_obstacles and self.config.obstacles.enabled:
                chosen = [
                    g.select(f[:, :, p].reshape(-1, 2)) if g is not None and p.any() else np.zeros((0, 2))
                    for g, (f, _), p in zip(gs, first, ps)
                ]
            self.timings["obstacles"] += time.perf_counter() - t
            second_idx = [i for i, c in enumerate(chosen) if len(c)]
            final = list(first)
            if second_idx:
                again, _, _ = self._pass(
                    [hs[i] for i in second_idx], [ps[i] for i in second_idx], [chosen[i] for i in second_idx], "pass2",
                    reuse=(enc, np.asarray(second_idx)), base=[first_scenes[i] for i in second_idx],
                )
                for i, paths in zip(second_idx, again):
                    final[i] = paths
            stop = self.stops_at_obstacles(use_obstacles)
            for (paths, prob), h, g, p, c, (first_paths, first_prob) in zip(final, hs, gs, ps, chosen, first):
                paths, prob = rank_modes(paths, prob, self.lead)
                pred = Prediction(paths, p, c, rank_modes(first_paths, first_prob, self.lead)[0], prob)
                if stop:
                    t = time.perf_counter()
                    pred = stopped(pred, h, g)
                    self.timings["obstacles"] += time.perf_counter() - t
                results.append(pred)
        self.timings = dict(self.timings)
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
            self.timings = {}
            paths = np.full((self.num_modes, self.config.model.t_pred, n, 2), np.nan)
            return Prediction(paths, predicted, np.zeros((0, 2)), paths)
        return self.predict_many([history], [obstacle_nodes], [predicted], use_obstacles)[0]
