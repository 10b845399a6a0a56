"""``stgnit-eval``: the paper's Table 1 and ablations on ETH/UCY, per the protocol.

Example::

    stgnit-eval --data-root ../shared/data --out out/eval

Writes ``OUT/results.md``, ``OUT/results.json`` and one PNG per scene
(``OUT/<scene>.png``), and prints the Markdown. Uses the shipped weights
(``stgnit_ros/weights``) unless ``--weights DIR`` is given.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from stgnit_ros.core.baselines import cvm, cvm_fan, fit_fan_angle
from stgnit_ros.core.history import complete_condition
from stgnit_ros.core.metrics import ErrorTally, min_ade_fde
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.predictor import Prediction, TwoPassPredictor, stopped
from stgnit_ros.data.eth_ucy import CONDITIONS, SCENES, Window, default_data_root, load_split, load_test_recordings, windows
from stgnit_ros.weights import weights_dir

#: The simulated test scenes (``--dataset sim``): ``stgnit_sim.pt`` if shipped, else the default ``stgnit_all.pt``.
SIM_SCENE = "sim"
SCENE_ORDER = [*SCENES, SIM_SCENE]
MODELS = ("stgnit", "cvm", "cvm3", "stgnit_wo_obs", "stgnit_wo_code", "stgnit_wo_clu", "stgnit_no_stop")
ABLATION_CONDITIONS = ("f", "p")
LABELS = {
    "stgnit": "STGN-IT",
    "cvm": "CVM",
    "cvm3": "CVM-3",
    "stgnit_wo_obs": "STGN-IT w/o obstacle nodes",
    "stgnit_wo_code": "STGN-IT w/o observation codes",
    "stgnit_wo_clu": "STGN-IT w/o clustering",
    "stgnit_no_stop": "STGN-IT without the stop layer (learned steering only)",
}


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


def _score(tally: SceneTally, model: str, cond: str, w: Window, paths: np.ndarray, probabilities: np.ndarray | None = None) -> None:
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


def _gt_inside(tally: SceneTally, cond: str, w: Window) -> None:
    if w.grid is not None:
        pts = w.future[:, w.scored].reshape(-1, 2)
        tally.add_inside("ground_truth", cond, int(w.grid.contains_occupied(pts).sum()), len(pts))


def _obstacle_nodes(predictor: TwoPassPredictor, ws: list[Window], use_obstacles: bool) -> list[ObstacleNodes | None]:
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


def _stgnit_predictions(
    predictor: TwoPassPredictor, ws: list[Window], use_obstacles: bool, nodes: list[ObstacleNodes | None] | None = None
) -> list[Prediction]:
    """``nodes``: the windows' obstacle nodes (default: :func:`_obstacle_nodes`)."""
    nodes = nodes if nodes is not None else _obstacle_nodes(predictor, ws, use_obstacles)
    return predictor.predict_many([w.history for w in ws], nodes, [w.predict for w in ws], use_obstacles=use_obstacles)


def scene_recordings(scene: str, data_root: Path, sim_cache: Path | None = None) -> tuple[list, list]:
    """``(test recordings, training recordings)`` of a test scene; ``sim`` = the simulated test scenes."""
    if scene == SIM_SCENE:
        from stgnit_ros.data.simulated import load_simulated

        return load_simulated("test", cache_dir=sim_cache), load_simulated("train", cache_dir=sim_cache)
    return load_test_recordings(data_root, scene), load_split(data_root, scene, "train")


def evaluate_scene(
    scene: str,
    data_root: Path,
    weights: Path,
    max_windows: int | None,
    progress: bool,
    sim_cache: Path | None = None,
) -> tuple[SceneTally, dict[str, Any]]:
    """Evaluate every model available for ``scene`` under every condition."""
    tally = SceneTally()
    recs, train_recs = scene_recordings(scene, data_root, sim_cache)
    train_ws = [w for r in train_recs for w in windows(r, "p")]
    angle = fit_fan_angle([w.history for w in train_ws], [w.future for w in train_ws], [w.scored for w in train_ws])
    predictors: dict[str, TwoPassPredictor] = {}
    for model in ("stgnit", "stgnit_wo_code", "stgnit_wo_clu"):
        path = model_path(weights, model, scene)
        if path.exists():
            predictors[model] = TwoPassPredictor.load(path)
    figure_case: dict[str, Any] = {"score": -1}
    for cond in CONDITIONS:
        ws = [w for r in recs for w in windows(r, cond)]
        if max_windows is not None:
            ws = ws[:max_windows]
        desc = f"{scene} {cond}"
        for w in tqdm(ws, desc=f"{desc} baselines", disable=not progress, leave=False):
            _score(tally, "cvm", cond, w, cvm(w.history))
            _score(tally, "cvm3", cond, w, cvm_fan(w.history, angle))
            _gt_inside(tally, cond, w)
        for model, predictor in predictors.items():
            if model != "stgnit" and cond not in ABLATION_CONDITIONS:
                continue
            if progress:
                print(f"  {desc}: {model} on {len(ws)} windows", flush=True)
            if model == "stgnit" and predictor.stops_at_obstacles() and any(w.grid is not None for w in ws):
                # One prediction without core/stopping.py: the network's own second pass (scored as
                # stgnit_no_stop on scenes with a map), then stopped as the predictor would.
                nodes = _obstacle_nodes(predictor, ws, use_obstacles=True)
                raw = _stgnit_predictions(predictor.without_stop_layer(), ws, use_obstacles=True, nodes=nodes)
                preds = [stopped(pr, w.history, g) for w, pr, g in zip(ws, raw, nodes)]
                for w, pr in zip(ws, raw):
                    if w.grid is not None:
                        _score(tally, "stgnit_no_stop", cond, w, pr.paths)
            else:
                preds = _stgnit_predictions(predictor, ws, use_obstacles=True)
            for w, pr in zip(ws, preds):
                _score(tally, model, cond, w, pr.paths, pr.probabilities if predictor.ranked else None)
                if model == "stgnit":  # the first pass is the model without obstacle nodes
                    _score(tally, "stgnit_wo_obs", cond, w, pr.first_pass)
                if model == "stgnit" and cond == "p-c":
                    score = int((w.scored & ~complete_condition(w.history)).sum()) * 10 + len(pr.obstacles)
                    if score > figure_case["score"]:
                        figure_case = {"score": score, "window": w, "prediction": pr}
    return tally, {"cvm3_angle_deg": float(np.rad2deg(angle)), "figure": figure_case}


def plot_case(path: Path, scene: str, case: dict[str, Any]) -> None:
    """Sample predictions: history with gaps marked, ground truth, the 3 candidates, obstacles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w: Window = case["window"]
    pr: Prediction = case["prediction"]
    fig, ax = plt.subplots(figsize=(8, 8))
    pts = np.concatenate([w.history.reshape(-1, 2), w.future.reshape(-1, 2)])
    pts = pts[np.isfinite(pts).all(axis=1)]
    lo, hi = pts.min(axis=0) - 1.5, pts.max(axis=0) + 1.5
    if w.grid is not None:
        cells = w.grid.cell_centres()
        near = ((cells >= lo) & (cells <= hi)).all(axis=1)
        ax.scatter(*cells[near].T, s=4, c="0.3", marker="s", label="occupied cells")
    if len(pr.obstacles):
        ax.scatter(*pr.obstacles.T, s=40, facecolors="none", edgecolors="orange", label="obstacle nodes (pass 2)")
    colors = ["tab:blue", "tab:purple", "tab:cyan"]
    first = True
    for i in range(w.history.shape[1]):
        h = w.history[:, i]
        obs = np.isfinite(h).all(axis=1)
        ax.plot(*h[obs].T, "-o", c="k", ms=3, lw=1, label="history" if first else None)
        gaps = np.nonzero(~obs)[0]
        if len(gaps) and obs.sum() >= 2:
            steps = np.nonzero(obs)[0]
            gx = np.interp(gaps, steps, h[obs, 0])
            gy = np.interp(gaps, steps, h[obs, 1])
            ax.scatter(gx, gy, marker="x", c="red", s=30, label="gap (unobserved step)" if first else None)
        if w.scored[i]:
            ax.plot(*w.future[:, i].T, "--", c="tab:green", lw=1.5, label="ground truth" if first else None)
            for k in range(pr.paths.shape[0]):
                ax.plot(*pr.paths[k, :, i].T, "-", c=colors[k % 3], lw=1.2, alpha=0.9, label=f"mode {k}" if first else None)
            first = False
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_title(f"{scene} ({w.recording}, window {w.start}, condition p-c)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _fmt(cell: dict[str, Any] | None) -> str:
    if not cell or cell.get("n", 0) == 0:
        return "n/a"
    return f"{cell['ade']:.2f}/{cell['fde']:.2f} ({cell['n']})"


def _fmt_k1(cell: dict[str, Any] | None) -> str:
    if not cell or "ade1" not in cell:
        return "n/a"
    return f"{cell['ade1']:.2f}/{cell['fde1']:.2f} ({cell['n']})"


def build_results(tallies: dict[str, SceneTally]) -> dict[str, Any]:
    """The ``results.json`` structure, with scene ``avg`` = plain mean of five scenes."""
    res: dict[str, Any] = {"models": {}, "inside_obstacles": {}, "incomplete": {}}
    for model in MODELS:
        for cond in CONDITIONS:
            per: dict[str, Any] = {}
            for scene, t in tallies.items():
                tl = t.errors.get(model, {}).get(cond)
                if tl is not None and tl.n:
                    per[scene] = {"ade": tl.ade, "fde": tl.fde, "n": tl.n}
                    t1 = t.k1.get(model, {}).get(cond)
                    if t1 is not None and t1.n:
                        per[scene].update(ade1=t1.ade, fde1=t1.fde)
                    if model == "stgnit":
                        res["incomplete"].setdefault(cond, {})[scene] = tl.n_incomplete
            if per and all(s in per for s in SCENES) and len(tallies) == len(SCENES):
                keys = [key for key in ("ade", "fde", "ade1", "fde1") if all(key in per[s] for s in SCENES)]
                per["avg"] = {key: float(np.mean([per[s][key] for s in SCENES])) for key in keys}
                per["avg"]["n"] = int(sum(per[s]["n"] for s in SCENES))
            if per:
                res["models"].setdefault(model, {})[cond] = per
    res["reliability"] = reliability_table(tallies)
    for scene, t in tallies.items():
        for model, conds in t.inside.items():
            for cond, (hits, total) in conds.items():
                if total:
                    res["inside_obstacles"].setdefault(scene, {}).setdefault(model, {})[cond] = hits / total
    return res


#: Bin edges of the reliability table (probability of the top-ranked mode).
RELIABILITY_BINS = (0.0, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0001)


def reliability_table(tallies: dict[str, SceneTally]) -> dict[str, dict[str, list[dict[str, float]]]]:
    """Per model and condition (scenes pooled): for each bin of the top mode's predicted probability,
    ``{"lo", "hi", "n", "mean_probability", "top_is_best"}`` (how often the top mode is the best of K)."""
    out: dict[str, dict[str, list[dict[str, float]]]] = {}
    keys = sorted({k for t in tallies.values() for k in t.reliability})
    for model, cond in keys:
        pairs = np.concatenate([a for t in tallies.values() for a in t.reliability.get((model, cond), [])])
        rows = []
        for lo, hi in zip(RELIABILITY_BINS[:-1], RELIABILITY_BINS[1:]):
            inb = (pairs[:, 0] >= lo) & (pairs[:, 0] < hi)
            if inb.any():
                rows.append({"lo": lo, "hi": min(hi, 1.0), "n": int(inb.sum()), "mean_probability": float(pairs[inb, 0].mean()),
                             "top_is_best": float(pairs[inb, 1].mean())})
        out.setdefault(model, {})[cond] = rows
    return out


#: Goals of STGN-IT v2 (issue 9): five-scene averages against baselines of the same run.
CVM3_RATIO_GOAL = 0.80  # minADE_3 and minFDE_3 <= this x CVM-3's, in f, p and p-c
PC_OVER_F_GOAL = 1.10  # p-c minADE_3 <= this x f's
TOP1_OVER_CV_GOAL = 0.95  # ADE_1 and FDE_1 of the top-ranked mode <= this x constant velocity's
INSIDE_MARGIN = 0.005  # hotel: share of predicted points in occupied cells <= ground truth + 0.5 pp
ABLATION_WORSE_GOAL = 1.03  # each ablation >= 3 % worse than the full model on p (hotel, univ)
SIM_INSIDE_GOAL = 0.001  # simulated test scenes: <= 0.1 % of predicted points in occupied cells
SIM_CVM3_GOAL = 0.85  # simulated test scenes: minADE_3 <= this x CVM-3's


def goal_rows(res: dict[str, Any]) -> list[tuple[str, str, bool]]:
    """``(goal, measured, met)`` for every goal that the results allow to check."""
    rows: list[tuple[str, str, bool]] = []
    models = res["models"]

    def cell(model: str, cond: str, scene: str = "avg") -> dict[str, Any] | None:
        return models.get(model, {}).get(cond, {}).get(scene)

    for cond in CONDITIONS:
        a, c3, cv = cell("stgnit", cond), cell("cvm3", cond), cell("cvm", cond)
        if a and c3:
            ra, rf = a["ade"] / c3["ade"], a["fde"] / c3["fde"]
            rows.append((f"`{cond}` minADE_3 and minFDE_3 <= {CVM3_RATIO_GOAL:.2f} x CVM-3", f"{ra:.3f} x / {rf:.3f} x",
                         ra <= CVM3_RATIO_GOAL and rf <= CVM3_RATIO_GOAL))
        if a and cv and "ade1" in a and "ade1" in cv:
            ra, rf = a["ade1"] / cv["ade1"], a["fde1"] / cv["fde1"]
            rows.append((f"`{cond}` top mode ADE_1 and FDE_1 <= {TOP1_OVER_CV_GOAL:.2f} x CVM", f"{ra:.3f} x / {rf:.3f} x",
                         ra <= TOP1_OVER_CV_GOAL and rf <= TOP1_OVER_CV_GOAL))
    f, pc = cell("stgnit", "f"), cell("stgnit", "p-c")
    if f and pc:
        r = pc["ade"] / f["ade"]
        rows.append((f"`p-c` minADE_3 <= {PC_OVER_F_GOAL:.2f} x `f`", f"{r:.3f} x", r <= PC_OVER_F_GOAL))
    inside = res["inside_obstacles"].get("hotel", {})
    for cond in CONDITIONS:
        gt, full, wo = (inside.get(m, {}).get(cond) for m in ("ground_truth", "stgnit", "stgnit_wo_obs"))
        if gt is not None and full is not None:
            rows.append((f"hotel `{cond}`: in obstacles <= ground truth + 0.5 pp", f"{100 * full:.2f} % vs {100 * gt:.2f} %",
                         full <= gt + INSIDE_MARGIN))
        learned = inside.get("stgnit_no_stop", {}).get(cond)
        if gt is not None and learned is not None:
            rows.append((f"hotel `{cond}`, learned only (no stop layer): in obstacles <= ground truth + 0.5 pp",
                         f"{100 * learned:.2f} % vs {100 * gt:.2f} %", learned <= gt + INSIDE_MARGIN))
        if full is not None and wo is not None:
            rows.append((f"hotel `{cond}`: in obstacles < without obstacle nodes", f"{100 * full:.2f} % vs {100 * wo:.2f} %", full < wo))
    sim_inside = res["inside_obstacles"].get(SIM_SCENE, {})
    for cond in CONDITIONS:
        for key, label in (("stgnit", ""), ("stgnit_no_stop", ", learned only (no stop layer)")):
            full = sim_inside.get(key, {}).get(cond)
            if full is not None:
                rows.append((f"sim `{cond}`{label}: in obstacles <= {100 * SIM_INSIDE_GOAL:.1f} %", f"{100 * full:.2f} %",
                             full <= SIM_INSIDE_GOAL))
        a, c3 = cell("stgnit", cond, SIM_SCENE), cell("cvm3", cond, SIM_SCENE)
        if a and c3:
            r = a["ade"] / c3["ade"]
            rows.append((f"sim `{cond}`: minADE_3 <= {SIM_CVM3_GOAL:.2f} x CVM-3", f"{r:.3f} x", r <= SIM_CVM3_GOAL))
    for model in ("stgnit_wo_obs", "stgnit_wo_code", "stgnit_wo_clu"):
        for scene, abl in models.get(model, {}).get("p", {}).items():
            full = cell("stgnit", "p", scene)
            if model == "stgnit_wo_obs" and scene not in res["inside_obstacles"]:
                continue  # no map: no obstacle nodes, the two are the same model
            if full and scene != "avg":
                r = abl["ade"] / full["ade"]
                rows.append((f"{LABELS[model]} >= 3 % worse than full on `p` ({scene})",
                             f"{abl['ade']:.3f} vs {full['ade']:.3f} ADE ({100 * (r - 1):+.1f} %)", r >= ABLATION_WORSE_GOAL))
    return rows


def render_markdown(res: dict[str, Any], meta: dict[str, Any]) -> str:
    """Markdown tables: Table 1, ablations, obstacle shares, goals."""
    scenes = [s for s in [*SCENE_ORDER, "avg"] if any(s in res["models"].get(m, {}).get(c, {}) for m in MODELS for c in CONDITIONS)]
    lines = ["# STGN-IT on ETH/UCY (leave-one-scene-out)", ""]
    lines.append(
        "minADE_3/minFDE_3 in metres (pedestrians scored); avg = plain mean of the five scenes. "
        "Conditions per `shared/protocol.md`: `f` complete histories, `p` observed at t0 and 3+ of 8 steps, "
        "`p-c` as `p` after the hash removal of 10 % of observations. One STGN-IT model per test scene, "
        "trained in pad mode, serves all three conditions."
    )
    lines += ["", "## Table 1", "", "| scene | model | f | p | p-c |", "|---|---|---|---|---|"]
    for scene in scenes:
        for model in ("stgnit", "cvm", "cvm3"):
            cells = [_fmt(res["models"].get(model, {}).get(c, {}).get(scene)) for c in CONDITIONS]
            lines.append(f"| {scene} | {LABELS[model]} | " + " | ".join(cells) + " |")
    inc = res.get("incomplete", {})
    if inc:
        lines += ["", "Scored pedestrians with an incomplete history (STGN-IT rows):", ""]
        present = [s for s in SCENE_ORDER if any(s in inc.get(c, {}) for c in CONDITIONS)]
        lines += ["| condition | " + " | ".join(present) + " |"]
        lines += ["|---|" + "---|" * len(present)]
        for c in CONDITIONS:
            lines.append(f"| {c} | " + " | ".join(str(inc.get(c, {}).get(s, "n/a")) for s in present) + " |")
    lines += [
        "",
        "## Top-ranked mode (ADE_1/FDE_1)",
        "",
        "K = 1: STGN-IT's first published path (the single guess, `guess_mode`, with the shipped weights; "
        "for a model without one the most likely mode), CVM's path, CVM-3's first path (= CVM).",
        "",
        "| scene | model | f | p | p-c |",
        "|---|---|---|---|---|",
    ]
    for scene in scenes:
        for model in ("stgnit", "cvm"):
            cells = [_fmt_k1(res["models"].get(model, {}).get(c, {}).get(scene)) for c in CONDITIONS]
            lines.append(f"| {scene} | {LABELS[model]} K=1 | " + " | ".join(cells) + " |")
    rel = res.get("reliability", {}).get("stgnit", {})
    if rel:
        lines += ["", "## Reliability of the top mode (scenes pooled)", "",
                  "Mean predicted probability of the first published path (the top-ranked mode) against how often it is "
                  "the best of the K modes.", "",
                  "| condition | probability bin | n | mean probability | top mode is best |", "|---|---|---|---|---|"]
        for c in CONDITIONS:
            for r in rel.get(c, []):
                lines.append(f"| {c} | [{r['lo']:.1f}, {r['hi']:.1f}) | {r['n']} | {r['mean_probability']:.3f} | {r['top_is_best']:.3f} |")
    lines += ["", "## Ablations (minADE_3/minFDE_3)", "", "| scene | model | f | p |", "|---|---|---|---|"]
    for scene in scenes:
        for model in ("stgnit", "stgnit_no_stop", "stgnit_wo_obs", "stgnit_wo_code", "stgnit_wo_clu"):
            cells = [_fmt(res["models"].get(model, {}).get(c, {}).get(scene)) for c in ABLATION_CONDITIONS]
            if any(c != "n/a" for c in cells):
                lines.append(f"| {scene} | {LABELS[model]} | " + " | ".join(cells) + " |")
    lines += ["", "## Predicted points inside occupied cells (all K modes, scored pedestrians)", ""]
    lines += ["Only eth and hotel have obstacle maps; univ, zara1, zara2 are evaluated with no known obstacles.", ""]
    lines += ["STGN-IT stops a path before the first occupied cell it would enter (`core/stopping.py`); "
              "\"learned only\" is the network's own second pass without that layer.", ""]
    lines += ["| scene | condition | ground truth | STGN-IT | learned only | w/o obstacle nodes | CVM | CVM-3 |",
              "|---|---|---|---|---|---|---|---|"]
    for scene, models in res["inside_obstacles"].items():
        for c in CONDITIONS:
            vals = [models.get(m, {}).get(c) for m in ("ground_truth", "stgnit", "stgnit_no_stop", "stgnit_wo_obs", "cvm", "cvm3")]
            lines.append(f"| {scene} | {c} | " + " | ".join("n/a" if v is None else f"{100 * v:.2f} %" for v in vals) + " |")
    goals = goal_rows(res)
    if goals:
        lines += ["", "## Goals", "", "| goal | measured | met |", "|---|---|---|"]
        lines += [f"| {g} | {m} | {'yes' if ok else '**no**'} |" for g, m, ok in goals]
    lines += ["", "## Run", ""]
    for key, value in meta.items():
        lines.append(f"- {key}: {value}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data-root", type=Path, default=default_data_root())
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--weights", type=Path, default=None, help="folder of <model>_<scene>.pt (default: shipped weights)")
    parser.add_argument("--scenes", nargs="+", choices=list(SCENES), default=list(SCENES))
    parser.add_argument(
        "--dataset", choices=["eth_ucy", "sim"], default="eth_ucy",
        help="sim: the simulated test scenes (stgnit_sim.pt if present, else stgnit_all.pt)",
    )
    parser.add_argument("--sim-cache", type=Path, default=Path("runs/sim_cache"), help="cache folder of simulated scenes")
    parser.add_argument("--max-windows", type=int, default=None, help="evaluate only the first N windows per scene and condition")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    scenes = [SIM_SCENE] if args.dataset == "sim" else args.scenes
    if args.dataset == "eth_ucy" and not (args.data_root / "eth_ucy").exists():
        parser.error(f"no ETH/UCY data under {args.data_root} (expected {args.data_root}/eth_ucy)")
    torch.set_num_threads(args.threads)
    weights = args.weights or weights_dir()
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    tallies: dict[str, SceneTally] = {}
    meta: dict[str, Any] = {"weights": str(weights), "data_root": str(args.data_root)}
    for scene in scenes:
        if not args.quiet:
            print(f"scene {scene}", flush=True)
        tally, info = evaluate_scene(scene, args.data_root, weights, args.max_windows, not args.quiet, args.sim_cache)
        tallies[scene] = tally
        meta[f"cvm3_angle_deg[{scene}]"] = f"{info['cvm3_angle_deg']:.0f} (fitted on the scene's training split)"
        if info["figure"]["score"] >= 0:
            plot_case(args.out / f"{scene}.png", scene, info["figure"])
    meta["seconds"] = f"{time.time() - t0:.0f}"
    meta["max_windows"] = args.max_windows
    res = build_results(tallies)
    (args.out / "results.json").write_text(json.dumps(res, indent=2))
    md = render_markdown(res, meta)
    (args.out / "results.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
