"""Evaluating trained models on ETH/UCY (and the simulated scenes) per the protocol: every model and baseline
of one test scene under the conditions ``f``, ``p``, ``p-c``, tallied per (model, condition).

:func:`evaluate_scene` runs one scene; :mod:`stgnit_ros.learn.results` turns the tallies into ``results.json``
and the Markdown tables; :func:`run_evaluation` does both for several scenes and writes the files.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from stgnit_ros.config import ModelConfig
from stgnit_ros.core.baselines import cvm, cvm_fan, fit_fan_angle, lscv, lscv_fan, stopped_paths
from stgnit_ros.core.history import complete_condition
from stgnit_ros.core.metrics import ErrorTally, min_ade_fde
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.predictor import Prediction, TwoPassPredictor, stopped
from stgnit_ros.core.smoothing import smooth_history
from stgnit_ros.data.eth_ucy import CONDITIONS, SCENES, Window, load_split, load_test_recordings, windows

#: The simulated test scenes (``--dataset sim``): ``stgnit_sim.pt`` if shipped, else the default ``stgnit_all.pt``.
SIM_SCENE = "sim"
SCENE_ORDER = [*SCENES, SIM_SCENE]
MODELS = ("stgnit", "cvm", "cvm3", "cvm3_stop", "lscv", "lscv3", "cvm_smooth", "cvm3_smooth",
          "stgnit_wo_obs", "stgnit_wo_obs_stop", "stgnit_wo_code",
          "stgnit_wo_clu", "stgnit_no_stop")
#: The baselines: constant velocity (CVM, CVM-3), CVM-3 through the stop layer on scenes with a map (equal to CVM-3
#: elsewhere), the least-squares line through the last 4 observed steps (LSCV, LSCV-3 with CVM-3's angle), and CVM /
#: CVM-3 on the smoothed history (:func:`core.smoothing.smooth_history`: the network's input with ``smooth_history``).
BASELINES = ("cvm", "cvm3", "cvm3_stop", "lscv", "lscv3", "cvm_smooth", "cvm3_smooth")
ABLATION_CONDITIONS = ("f", "p")
#: A tracker's jitter: ``p`` with Gaussian noise of ``JITTER_SIGMA`` metres on every observed history position
#: (seeded by the window, futures untouched).
JITTER_CONDITION = "p+jitter"
JITTER_SIGMA = 0.05
EVAL_CONDITIONS = (*CONDITIONS, JITTER_CONDITION)


def jittered(w: Window, sigma: float = JITTER_SIGMA) -> Window:
    """Window ``w`` with Gaussian noise of ``sigma`` metres on every observed history position; the noise is seeded
    by the window (recording and start step), so every run and every model sees the same; the future is untouched."""
    seed = int.from_bytes(hashlib.sha256(f"{w.recording}:{w.start}".encode()).digest()[:8], "little")
    noise = np.random.default_rng(seed).normal(0.0, sigma, w.history.shape)
    return replace(w, history=w.history + noise)  # NaN gaps stay NaN


def condition_windows(rec: Any, cond: str) -> list[Window]:
    """Every window of recording ``rec`` under condition ``cond`` (the three of ``docs/conditions.md``, or
    :data:`JITTER_CONDITION`: the ``p`` windows with their histories jittered)."""
    if cond == JITTER_CONDITION:
        return [jittered(w) for w in windows(rec, "p")]
    return windows(rec, cond)


def baseline_paths(w: Window, angle: float, model: ModelConfig | None = None) -> dict[str, np.ndarray]:
    """``{baseline: [K, T_pred, N, 2]}`` of :data:`BASELINES` on window ``w`` (``angle``: CVM-3's, radians; ``model``:
    the smoother's settings, default ``ModelConfig``'s)."""
    fan = cvm_fan(w.history, angle)
    mc = model or ModelConfig()
    smooth = smooth_history(w.history, mc.smooth_accel, mc.smooth_deadband)
    return {"cvm": cvm(w.history), "cvm3": fan, "cvm3_stop": stopped_paths(fan, w.history, w.grid),
            "lscv": lscv(w.history), "lscv3": lscv_fan(w.history, angle),
            "cvm_smooth": cvm(smooth), "cvm3_smooth": cvm_fan(smooth, angle)}


@dataclass
class SceneTally:
    """Per (model, condition) error tallies and obstacle shares of one scene."""

    errors: dict[str, dict[str, ErrorTally]] = field(default_factory=dict)
    k1: dict[str, dict[str, ErrorTally]] = field(default_factory=dict)
    inside: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    #: (model, condition) -> list of ``[S, 2]`` arrays: top-mode probability, 1.0 if the top mode is the best.
    reliability: dict[tuple[str, str], list[np.ndarray]] = field(default_factory=dict)

    def tally(self, model: str, cond: str, table: str = "errors") -> ErrorTally:
        return getattr(self, table).setdefault(model, {}).setdefault(cond, ErrorTally())

    def add_inside(self, model: str, cond: str, hits: int, total: int) -> None:
        acc = self.inside.setdefault(model, {}).setdefault(cond, [0, 0])
        acc[0] += hits
        acc[1] += total


def model_path(weights: Path, model: str, scene: str) -> Path:
    """Checkpoint file of ``model`` (stgnit, stgnit_wo_code, stgnit_wo_clu) for a test scene.

    The simulated test scenes use ``stgnit_sim.pt`` if there is one, else the default model
    ``stgnit_all.pt`` (trained on every ETH/UCY recording and the simulated *training* scenes:
    the test scenes are held out of both)."""
    path = weights / f"{model}_{scene}.pt"
    if scene == SIM_SCENE and model == "stgnit" and not path.exists():
        return weights / "stgnit_all.pt"
    return path


def score_window(tally: SceneTally, model: str, cond: str, w: Window, paths: np.ndarray, probabilities: np.ndarray | None = None) -> None:
    """Tally minADE_K/minFDE_K, the first path's ADE_1/FDE_1 (a model's first published path: its single
    guess, else its most likely mode; a baseline's first path), the points inside obstacles and, with
    ``probabilities [K, N]``, the reliability pairs."""
    m = w.scored
    ade, fde = min_ade_fde(paths[:, :, m], w.future[:, m])
    incomplete = ~complete_condition(w.history[:, m])
    tally.tally(model, cond).add(ade, fde, incomplete)
    a1, f1 = min_ade_fde(paths[:, :, m], w.future[:, m], k=1)
    tally.tally(model, cond, "k1").add(a1, f1)
    if probabilities is not None and m.any():
        err = np.linalg.norm(paths[:, :, m] - w.future[None, :, m], axis=-1).mean(axis=1)  # [K, S]
        pair = np.stack([probabilities[0, m], (err.argmin(axis=0) == 0).astype(np.float64)], axis=1)
        tally.reliability.setdefault((model, cond), []).append(pair)
    if w.grid is not None:
        pts = paths[:, :, m].reshape(-1, 2)
        tally.add_inside(model, cond, int(w.grid.contains_occupied(pts).sum()), len(pts))


def ground_truth_inside(tally: SceneTally, cond: str, w: Window) -> None:
    if w.grid is not None:
        pts = w.future[:, w.scored].reshape(-1, 2)
        tally.add_inside("ground_truth", cond, int(w.grid.contains_occupied(pts).sum()), len(pts))


def obstacle_nodes(predictor: TwoPassPredictor, ws: list[Window], use_obstacles: bool) -> list[ObstacleNodes | None]:
    """One ObstacleNodes per map (shared by its windows); None for windows without one."""
    cache: dict[int, ObstacleNodes] = {}
    nodes: list[ObstacleNodes | None] = []
    for w in ws:
        if w.grid is None or not use_obstacles:
            nodes.append(None)
            continue
        if id(w.grid) not in cache:
            cache[id(w.grid)] = ObstacleNodes(w.grid, predictor.config.obstacles)
        nodes.append(cache[id(w.grid)])
    return nodes


def stgnit_predictions(
    predictor: TwoPassPredictor, ws: list[Window], use_obstacles: bool, nodes: list[ObstacleNodes | None] | None = None
) -> list[Prediction]:
    """STGN-IT's prediction of every window in ``ws`` (one batched call); ``nodes``: the windows' obstacle nodes
    (default: :func:`obstacle_nodes`)."""
    nodes = nodes if nodes is not None else obstacle_nodes(predictor, ws, use_obstacles)
    return predictor.predict_many([w.history for w in ws], nodes, [w.predict for w in ws], use_obstacles=use_obstacles)


def scene_recordings(scene: str, data_root: Path, sim_cache: Path | None = None) -> tuple[list, list]:
    """``(test recordings, training recordings)`` of a test scene; ``sim`` = the simulated test scenes."""
    if scene == SIM_SCENE:
        from stgnit_ros.data.sim_dataset import load_simulated

        return load_simulated("test", cache_dir=sim_cache), load_simulated("train", cache_dir=sim_cache)
    return load_test_recordings(data_root, scene), load_split(data_root, scene, "train")


def evaluate_scene(
    scene: str,
    data_root: Path,
    weights: Path,
    max_windows: int | None,
    progress: bool,
    sim_cache: Path | None = None,
    backend: str = "torch",
) -> tuple[SceneTally, dict[str, Any]]:
    """Evaluate every model available for ``scene`` under every condition (the network run by ``backend``)."""
    tally = SceneTally()
    recs, train_recs = scene_recordings(scene, data_root, sim_cache)
    train_ws = [w for r in train_recs for w in windows(r, "p")]
    angle = fit_fan_angle([w.history for w in train_ws], [w.future for w in train_ws], [w.scored for w in train_ws])
    predictors: dict[str, TwoPassPredictor] = {}
    for model in ("stgnit", "stgnit_wo_code", "stgnit_wo_clu"):
        path = model_path(weights, model, scene)
        if path.exists():
            predictors[model] = TwoPassPredictor.load(path, backend=backend)
    figure_case: dict[str, Any] = {"score": -1}
    smoother = predictors["stgnit"].config.model if "stgnit" in predictors else None  # its settings for *_smooth
    for cond in EVAL_CONDITIONS:
        ws = [w for r in recs for w in condition_windows(r, cond)]
        if max_windows is not None:
            ws = ws[:max_windows]
        desc = f"{scene} {cond}"
        for w in tqdm(ws, desc=f"{desc} baselines", disable=not progress, leave=False):
            for name, paths in baseline_paths(w, angle, smoother).items():
                score_window(tally, name, cond, w, paths)
            ground_truth_inside(tally, cond, w)
        for model, predictor in predictors.items():
            if model != "stgnit" and cond not in ABLATION_CONDITIONS:
                continue
            if progress:
                print(f"  {desc}: {model} on {len(ws)} windows", flush=True)
            if model == "stgnit" and predictor.stops_at_obstacles() and any(w.grid is not None for w in ws):
                # One prediction without core/stopping.py: the network's own second pass (scored as
                # stgnit_no_stop on scenes with a map), then stopped as the predictor would.
                nodes = obstacle_nodes(predictor, ws, use_obstacles=True)
                raw = stgnit_predictions(predictor.without_stop_layer(), ws, use_obstacles=True, nodes=nodes)
                seen = predictor.network_histories([w.history for w in ws])
                preds = [stopped(pr, h, g) for h, pr, g in zip(seen, raw, nodes)]
                for w, h, pr, g in zip(ws, seen, raw, nodes):
                    if w.grid is not None:
                        score_window(tally, "stgnit_no_stop", cond, w, pr.paths)
                        # the model without obstacle nodes (its first pass) through the same stop layer
                        first = stopped(replace(pr, paths=pr.first_pass), h, g)
                        score_window(tally, "stgnit_wo_obs_stop", cond, w, first.paths)
            else:
                preds = stgnit_predictions(predictor, ws, use_obstacles=True)
            for w, pr in zip(ws, preds):
                score_window(tally, model, cond, w, pr.paths, pr.probabilities if predictor.ranked else None)
                if model == "stgnit":  # the first pass is the model without obstacle nodes
                    score_window(tally, "stgnit_wo_obs", cond, w, pr.first_pass)
                if model == "stgnit" and cond == "p-c":
                    score = int((w.scored & ~complete_condition(w.history)).sum()) * 10 + len(pr.obstacles)
                    if score > figure_case["score"]:
                        figure_case = {"score": score, "window": w, "prediction": pr}
    return tally, {"cvm3_angle_deg": float(np.rad2deg(angle)), "figure": figure_case}


def run_evaluation(scenes: list[str], data_root: Path, weights: Path, out: Path, max_windows: int | None = None,
                   progress: bool = True, sim_cache: Path | None = None,
                   log: Callable[[str], None] = print, backend: str = "torch") -> tuple[dict[str, Any], str]:
    """Evaluate ``scenes`` with the checkpoints in ``weights``; write ``out/results.json``, ``out/results.md`` and one
    figure per scene (``out/<scene>.png``). Returns ``(results, markdown)``."""
    from stgnit_ros.learn.figures import plot_case
    from stgnit_ros.learn.results import build_results, render_markdown

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    tallies: dict[str, SceneTally] = {}
    meta: dict[str, Any] = {"weights": str(weights), "data_root": str(data_root), "backend": backend}
    for scene in scenes:
        if progress:
            log(f"scene {scene}")
        tally, info = evaluate_scene(scene, data_root, weights, max_windows, progress, sim_cache, backend)
        tallies[scene] = tally
        meta[f"cvm3_angle_deg[{scene}]"] = f"{info['cvm3_angle_deg']:.0f} (fitted on the scene's training split)"
        if info["figure"]["score"] >= 0:
            plot_case(out / f"{scene}.png", scene, info["figure"])
    meta["seconds"] = f"{time.time() - t0:.0f}"
    meta["max_windows"] = max_windows
    res = build_results(tallies)
    (out / "results.json").write_text(json.dumps(res, indent=2))
    md = render_markdown(res, meta)
    (out / "results.md").write_text(md)
    return res, md
