"""Diagnostic: would the first path gain from a blend with constant velocity?

Usage: .venv/bin/python scripts/first_path_blend.py WEIGHTS_DIR OUT.json [SCENES]

For each ETH/UCY test scene (default all five) and condition, with that scene's
leave-one-scene-out model (``WEIGHTS_DIR/stgnit_<scene>.pt``, two passes and the stop layer
as ``stgnit-eval`` runs them): the ADE_1 / FDE_1 (m, scored pedestrians) of
``alpha * first path + (1 - alpha) * constant velocity`` for alpha = 0, 0.05, ..., 1.5
(alpha 1 = the published first path, 0 = constant velocity, > 1 = the network's correction
amplified). Then the five-scene ADE_1 / CV (plain mean of the scenes, as ``stgnit-eval``)
with one alpha for every scene and with each scene's alpha chosen on the other four scenes
(nested, so no scene's alpha sees its own errors). Measured with the shipped weights:
docs/results/diag/README.md, "The first path blended with constant velocity".
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import torch

from stgnit_ros.core.baselines import cvm
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.data.eth_ucy import CONDITIONS, SCENES, windows
from stgnit_ros.learn.evaluation import scene_recordings, stgnit_predictions

ALPHAS = np.round(np.arange(0.0, 1.5001, 0.05), 3)


def scene_curves(weights: Path, scene: str, data_root: Path) -> dict[str, dict[str, list[float] | int]]:
    """Per condition: ``{"ade": [A], "fde": [A], "n"}`` of the blend for every alpha of :data:`ALPHAS`."""
    recs, _ = scene_recordings(scene, data_root)
    predictor = TwoPassPredictor.load(weights / f"stgnit_{scene}.pt")
    out: dict[str, dict[str, list[float] | int]] = {}
    a = ALPHAS[:, None, None, None]
    for cond in CONDITIONS:
        ws = [w for r in recs for w in windows(r, cond)]
        ade, fde, n = np.zeros(len(ALPHAS)), np.zeros(len(ALPHAS)), 0
        for w, pr in zip(ws, stgnit_predictions(predictor, ws, use_obstacles=True)):
            m = w.scored
            if not m.any():
                continue
            first, cv = pr.paths[0][:, m], cvm(w.history)[0][:, m]  # [T_pred, S, 2]
            err = np.linalg.norm(a * first[None] + (1 - a) * cv[None] - w.future[None, :, m], axis=-1)  # [A, T_pred, S]
            ade += err.mean(axis=1).sum(axis=1)
            fde += err[:, -1].sum(axis=1)
            n += int(m.sum())
        out[cond] = {"ade": (ade / n).tolist(), "fde": (fde / n).tolist(), "n": n}
        print(f"{scene} {cond}: ADE_1 {ade[ALPHAS == 1.0][0] / n:.4f} m, CV {ade[0] / n:.4f} m, "
              f"best alpha {ALPHAS[ade.argmin()]:.2f}: {ade.min() / n:.4f} m", flush=True)
    return out


def summary(res: dict[str, dict[str, dict]]) -> None:
    """Five-scene ADE_1 / CV: published, best single alpha, nested alpha per scene."""
    one = int(np.argmin(abs(ALPHAS - 1.0)))
    for cond in CONDITIONS:
        ade = np.array([res[s][cond]["ade"] for s in SCENES])  # [5, A]
        cv = ade[:, 0].sum()  # alpha 0 = constant velocity
        total = ade.sum(axis=0) / cv
        picks = [int(np.argmin(np.delete(ade, i, axis=0).sum(axis=0))) for i in range(len(SCENES))]  # chosen on the other four
        nested = sum(ade[i, k] for i, k in enumerate(picks)) / cv
        chosen = dict(zip(SCENES, (float(ALPHAS[k]) for k in picks)))
        print(f"{cond}: published {total[one]:.4f}, one alpha for all {ALPHAS[total.argmin()]:.2f}: {total.min():.4f}, "
              f"nested {nested:.4f} (alphas {chosen})")


def main() -> None:
    weights, out = Path(sys.argv[1]), Path(sys.argv[2])
    scenes = sys.argv[3].split(",") if len(sys.argv) > 3 else list(SCENES)
    torch.set_num_threads(1)
    res = json.loads(out.read_text()) if out.exists() else {}
    res.pop("alphas", None)  # written first, from ALPHAS
    for scene in scenes:
        res[scene] = scene_curves(weights, scene, Path("../shared/data"))
        out.write_text(json.dumps({"alphas": ALPHAS.tolist(), **res}, indent=1))
    if all(s in res for s in SCENES):
        summary(res)


if __name__ == "__main__":
    main()
