"""``stgnit-bench radius``: what edge radii cost and give.

Edge radius (accuracy and latency)::

    stgnit-bench radius --scene univ --max-windows 300 --radii 0,10,10/2,6/2,4/2

evaluates one trained checkpoint on an ETH/UCY test scene (the evaluation's
windows and minADE_3 / minFDE_3) with the edge radius overridden at inference
(0 = fully connected), and times a tick at 50 and 200 pedestrians for each.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from stgnit_ros.bench.latency import radius_name, run_row
from stgnit_ros.bench.machine import machine_header
from stgnit_ros.core.metrics import ErrorTally, min_ade_fde
from stgnit_ros.core.obstacles import ObstacleNodes
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.core.service import ServiceConfig
from stgnit_ros.data.eth_ucy import load_test_recordings, windows
from stgnit_ros.learn.evaluation import model_path as eval_model_path
from stgnit_ros.weights import weights_dir


def run_radius(data_root: Path, scene: str = "univ", max_windows: int = 300, conditions: tuple[str, ...] = ("p", "p-c"),
               radii: tuple[tuple[float, float], ...] = ((0, 0), (10, 10), (10, 2), (6, 2), (4, 2)), weights: Path | None = None,
               model_path: Path | None = None, threads: int = 1, min_tracks: int = 0, latency_n: tuple[int, ...] = (50, 200),
               latency_ticks: int = 50, density: float = 0.25, out: Path | None = None) -> int:
    """Evaluate one checkpoint (``model_path``, else ``weights``' or the shipped ``stgnit_<scene>.pt``) on ``scene``'s
    first ``max_windows`` windows per condition with each edge radius ``(pedestrians, obstacles)`` in ``radii``
    (0 = fully connected), time ticks at ``latency_n`` pedestrians for each; print the table, write ``out`` (JSON).
    Returns the exit status (1: no checkpoint)."""
    path = model_path or eval_model_path(weights or weights_dir(), "stgnit", scene)
    if not path.is_file():
        print(f"checkpoint {path} not found (train it, or give --model-path / --weights)", file=sys.stderr)
        return 1
    torch.set_num_threads(threads)
    predictor = TwoPassPredictor.load(path)
    trained = predictor.config.model.edge_radius
    print("\n".join(machine_header()))
    print(f"checkpoint {path} (trained with edge_radius {trained}); scene {scene}, first {max_windows} windows per condition; "
          f"radii applied to windows with at least {min_tracks} pedestrians")
    recs = load_test_recordings(data_root, scene)
    base = predictor.config
    results = []
    for cond in conditions:
        ws = [w for r in recs for w in windows(r, cond)][: max_windows]
        cache: dict[int, ObstacleNodes] = {}
        nodes = []
        for w in ws:
            if w.grid is not None and id(w.grid) not in cache:
                cache[id(w.grid)] = ObstacleNodes(w.grid, base.obstacles)
            nodes.append(cache.get(id(w.grid)) if w.grid is not None else None)
        n_nodes = np.array([w.history.shape[1] for w in ws])
        for radius in radii:
            edge, obstacle = radius
            node = ServiceConfig(edge_radius=edge, obstacle_edge_radius=obstacle, edge_radius_min_tracks=min_tracks)
            predictor.config = replace(base, model=replace(base.model, **node.graph_limits()))  # as the node (and run_row) set them
            t = time.perf_counter()
            preds = predictor.predict_many([w.history for w in ws], nodes, [w.predict for w in ws])
            secs = time.perf_counter() - t
            tally = ErrorTally()
            for w, p in zip(ws, preds):
                ade, fde = min_ade_fde(p.paths[:, :, w.scored], w.future[:, w.scored])
                tally.add(ade, fde)
            results.append({"condition": cond, "radius": radius, "ade": tally.ade, "fde": tally.fde, "n": tally.n,
                            "ms_per_window": 1e3 * secs / max(len(ws), 1), "mean_nodes": float(n_nodes.mean())})
    predictor.config = base
    lat = {}
    for radius in radii:
        for n in latency_n:
            lat[(radius, n)] = run_row("stgnit", n, True, threads, latency_ticks, path, radius, density,
                                       min_tracks=min_tracks)
    print()
    print("| condition | edge radius | minADE_3 / minFDE_3 (m) | change vs fully connected | eval ms per window |"
          + "".join(f" tick p50 / p99 ms, n={n}, map |" for n in latency_n))
    print("|---|---|---|---|---|" + "---|" * len(latency_n))
    for r in results:
        full = next(x for x in results if x["condition"] == r["condition"] and x["radius"] == (0, 0)) if (0, 0) in radii else None
        change = f"{100 * (r['ade'] / full['ade'] - 1):+.1f} % / {100 * (r['fde'] / full['fde'] - 1):+.1f} %" if full else "-"
        name = radius_name(r["radius"])
        ticks = "".join(f" {lat[(r['radius'], n)].p50_ms:.1f} / {lat[(r['radius'], n)].p99_ms:.1f} |" for n in latency_n)
        print(f"| {r['condition']} | {name} | {r['ade']:.3f} / {r['fde']:.3f} ({r['n']}) | {change} | {r['ms_per_window']:.1f} |{ticks}")
    if out:
        out.write_text(json.dumps({"checkpoint": str(path), "scene": scene, "header": machine_header(), "accuracy": results,
                                        "latency": [{"radius": k[0], "n": k[1], "p50_ms": v.p50_ms, "p99_ms": v.p99_ms}
                                                    for k, v in lat.items()]}, indent=1) + "\n")
        print(f"wrote {out}")
    return 0
