"""Diagnostic: where the top mode's error comes from (one ETH/UCY test scene, condition p).

Usage: .venv/bin/python scripts/top_mode_diag.py SCENE CHECKPOINT

Prints the mean ADE (m, scored pedestrians) of: the most likely mode (``top``), the best of
the K modes (``oracle``), the probability-weighted mean path (``mean``), the mode of least
expected distance to the others under the mode probabilities (``mbr``), constant velocity
(``cv``) and the mode closest to constant velocity (``mode_near_cv``).
Figures in docs/results/diag/README.md.
"""

import sys
from pathlib import Path

import numpy as np
import torch

from stgnit_ros.core.baselines import cvm
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.data.eth_ucy import load_test_recordings, windows
from stgnit_ros.learn.evaluation import stgnit_predictions

torch.set_num_threads(1)


def main() -> None:
    scene, weights = sys.argv[1], Path(sys.argv[2])
    predictor = TwoPassPredictor.load(weights)
    ws = [w for r in load_test_recordings(Path("../shared/data"), scene) for w in windows(r, "p")]
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("top", "oracle", "mean", "mbr", "cv", "mode_near_cv")}
    for w, pr in zip(ws, stgnit_predictions(predictor, ws, True)):
        m = w.scored
        if not m.any():
            continue
        paths, future, prob = pr.paths[:, :, m], w.future[:, m], pr.probabilities[:, m]  # [K, T, S, 2], [T, S, 2], [K, S]
        cols = np.arange(m.sum())
        err = np.linalg.norm(paths - future[None], axis=-1).mean(axis=1)  # [K, S]
        rows["top"].append(err[0])
        rows["oracle"].append(err.min(axis=0))
        mean = (prob[:, None, :, None] * paths).sum(axis=0)  # [T, S, 2]
        rows["mean"].append(np.linalg.norm(mean - future, axis=-1).mean(axis=0))
        between = np.linalg.norm(paths[:, None] - paths[None], axis=-1).mean(axis=2)  # [K, K, S]
        rows["mbr"].append(err[(between * prob[None]).sum(axis=1).argmin(axis=0), cols])
        cv = cvm(w.history)[0][:, m]  # [T, S, 2]
        rows["cv"].append(np.linalg.norm(cv - future, axis=-1).mean(axis=0))
        rows["mode_near_cv"].append(err[np.linalg.norm(paths - cv[None], axis=-1).mean(axis=1).argmin(axis=0), cols])
    for key, values in rows.items():
        print(scene, key, round(float(np.concatenate(values).mean()), 4))


if __name__ == "__main__":
    main()
