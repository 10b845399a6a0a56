"""Stored figures of the shipped weights on a fixed evaluation subset (the regression fixture of test/system/test_weights.py).

For every checkpoint ``stgnit_ros/weights/*.pt``: its sha256 and, on each subset, minADE_3 and ADE_1 (the
first published path: the single guess, or the most likely mode) in metres, pedestrian-weighted over the
scored pedestrians, both passes (obstacle nodes where the subset has a map). Subsets:

- ``synthetic`` (always): 24 seeded scenes of straight walkers with occlusion gaps, every other one with a
  map of pillars (:func:`synthetic_subset`).
- ``eth_ucy`` (only with ``../shared/data``): the first 20 ``p`` windows of each test scene's recordings
  (``all_data/``, maps for eth and hotel).

After retraining the weights, rerun it (under a minute on 2 cores)::

    .venv/bin/python scripts/weights_fixture.py            # writes test/data/weights_figures.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from stgnit_ros.core.history import observed_mask, prediction_condition  # noqa: E402
from stgnit_ros.core.metrics import min_ade_fde  # noqa: E402
from stgnit_ros.core.obstacles import ObstacleNodes, OccupancyMap  # noqa: E402
from stgnit_ros.core.predictor import TwoPassPredictor  # noqa: E402
from stgnit_ros.data.eth_ucy import SCENES, Window, default_data_root, load_test_recordings, windows  # noqa: E402
from stgnit_ros.weights import weights_dir  # noqa: E402

FIGURES = REPO / "test" / "data" / "weights_figures.json"
ETH_UCY_WINDOWS = 20  # per test scene


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def checkpoints(folder: Path | None = None) -> list[Path]:
    """The shipped checkpoints, sorted by name."""
    return sorted((folder or weights_dir()).glob("*.pt"))


def synthetic_subset(count: int = 24, seed: int = 2024) -> list[Window]:
    """Seeded scenes of 3 to 10 walkers (0.2 to 1.6 m/s, slight turns), 20 % of history steps occluded
    (never t0); every other scene has a map of 0.4 m pillars every 2.5 m."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((240, 240), dtype=bool)  # 0.1 m cells from (-12, -12)
    for r in range(10, 240, 25):
        for c in range(10, 240, 25):
            occ[r : r + 4, c : c + 4] = True
    grid = OccupancyMap(occ, 0.1, np.array([-12.0, -12.0]), "map")
    out = []
    for s in range(count):
        n = int(rng.integers(3, 11))
        start = rng.uniform(-6, 6, (n, 2))
        speed = rng.uniform(0.08, 0.64, n)  # metres per 0.4 s step
        heading = rng.uniform(-np.pi, np.pi, n)
        turn = rng.normal(0.0, 0.03, n)
        angle = heading[None] + turn[None] * np.arange(20)[:, None]  # [20, n]
        steps = np.stack([np.cos(angle), np.sin(angle)], axis=-1) * speed[None, :, None]
        track = start[None] + np.cumsum(steps, axis=0) + rng.normal(0, 0.02, (20, n, 2))
        hist, fut = track[:8].copy(), track[8:]
        drop = rng.random((8, n)) < 0.2
        drop[-1] = False
        hist[drop] = np.nan
        predict = prediction_condition(hist)
        scored = predict & observed_mask(fut).all(axis=0)
        out.append(Window(hist, fut, predict, scored, np.arange(n), s, "synthetic", grid if s % 2 else None))
    return out


def eth_ucy_subset(data_root: Path) -> list[Window]:
    """The first ``ETH_UCY_WINDOWS`` ``p`` windows of each test scene (scenes in ``SCENES`` order)."""
    out = []
    for scene in SCENES:
        ws = [w for rec in load_test_recordings(data_root, scene) for w in windows(rec, "p")]
        out.extend(ws[:ETH_UCY_WINDOWS])
    return out


def has_eth_ucy(data_root: Path) -> bool:
    return (Path(data_root) / "eth_ucy" / "all_data").exists()


def figures(predictor: TwoPassPredictor, subset: list[Window]) -> dict[str, float]:
    """``{"min_ade_3", "ade_1", "n"}`` of ``predictor`` on ``subset`` (two passes, maps where given)."""
    nodes: dict[int, ObstacleNodes] = {}
    for w in subset:
        if w.grid is not None and id(w.grid) not in nodes:
            nodes[id(w.grid)] = ObstacleNodes(w.grid, predictor.config.obstacles)
    preds = predictor.predict_many(
        [w.history for w in subset], [None if w.grid is None else nodes[id(w.grid)] for w in subset], [w.predict for w in subset]
    )
    ade_k, ade_1 = [], []
    for w, pr in zip(subset, preds):
        m = w.scored
        ade_k.append(min_ade_fde(pr.paths[:, :, m], w.future[:, m])[0])
        ade_1.append(min_ade_fde(pr.paths[:, :, m], w.future[:, m], k=1)[0])
    ak, a1 = np.concatenate(ade_k), np.concatenate(ade_1)
    return {"min_ade_3": float(ak.mean()), "ade_1": float(a1.mean()), "n": int(len(ak))}


def compute(folder: Path | None = None, data_root: Path | None = None) -> dict:
    """The fixture: ``{"checkpoints": {file name: {"sha256", "synthetic": figures, ["eth_ucy": figures]}}}``."""
    torch.set_num_threads(1)
    data_root = Path(data_root or default_data_root())
    subsets = {"synthetic": synthetic_subset()}
    if has_eth_ucy(data_root):
        subsets["eth_ucy"] = eth_ucy_subset(data_root)
    out: dict = {"checkpoints": {}}
    for path in checkpoints(folder):
        predictor = TwoPassPredictor.load(path)
        entry = {"sha256": sha256(path)}
        for name, subset in subsets.items():
            entry[name] = figures(predictor, subset)
        out["checkpoints"][path.name] = entry
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--weights", type=Path, default=weights_dir(), help="folder of the checkpoints")
    parser.add_argument("--data-root", type=Path, default=default_data_root())
    parser.add_argument("--out", type=Path, default=FIGURES)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    result = compute(args.weights, args.data_root)
    result["note"] = "written by scripts/weights_fixture.py; rerun it after retraining the weights"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    for name, entry in result["checkpoints"].items():
        subsets = [(k, v) for k, v in entry.items() if k != "sha256"]
        cells = "  ".join(f"{k}: minADE_3 {v['min_ade_3']:.4f} ADE_1 {v['ade_1']:.4f} (n={v['n']})" for k, v in subsets)
        print(f"{name:28s} {cells}")
    if not has_eth_ucy(args.data_root):
        print(f"no ETH/UCY data under {args.data_root}: synthetic subset only")
    print(f"{args.out} written in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
