"""The evaluation's figure: one sample prediction of a scene (history with its gaps, ground truth, the modes, obstacles)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from stgnit_ros.core.predictor import Prediction
from stgnit_ros.data.eth_ucy import Window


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
