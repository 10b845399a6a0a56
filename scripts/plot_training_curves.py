"""Training curves of the shipped weights: validation minADE_3 against minutes trained.

Usage: .venv/bin/python scripts/plot_training_curves.py [OUT.png]   (default docs/results/training_curves.png)

Each shipped model is a chain of warm-started runs (``CHANGELOG.md``): the first (ETH/UCY +
simulated scenes) from ``docs/results/v2_stage1_logs/``, then ETH/UCY alone from
``docs/results/v2_stage2_logs/``, the single guess from ``docs/results/v2_stage3_logs/``, the moving
average of the weights from ``docs/results/v2_stage4_logs/``, and the last (every eighteenth
simulated window back in the mix) from ``stgnit_ros/weights/*.log.jsonl``, drawn end to end on one
time axis. The first and the last run validate on other windows (theirs include simulated ones), so
the curve jumps where they start or end (dotted lines); the runs between validate on the same
windows (the last two: the averaged weights).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("eth", "hotel", "univ", "zara1", "zara2", "wo_code_hotel", "wo_clu_hotel", "wo_code_univ", "wo_clu_univ")
RUNS = ("docs/results/v2_stage1_logs", "docs/results/v2_stage2_logs", "docs/results/v2_stage3_logs",
          "docs/results/v2_stage4_logs", "stgnit_ros/weights")
STYLES = ("--", "-", "-", "-", "--")
WIDTHS = (1.2, 1.2, 1.6, 2.0, 2.6)


def _log(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs/results/training_curves.png"
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=False)
    for name in NAMES:
        paths = [ROOT / folder / f"stgnit_{name}.log.jsonl" for folder in RUNS]
        if not all(p.exists() for p in paths):
            continue
        ax = axes[0] if not name.startswith("wo_") else axes[1]
        offset, colour = 0.0, None
        for k, (path, style) in enumerate(zip(paths, STYLES)):
            log = _log(path)
            (line,) = ax.plot([offset + r["elapsed_s"] / 60.0 for r in log], [r["val_ade"] for r in log], style,
                              color=colour, alpha=0.6 if k == 0 else 1.0, lw=WIDTHS[k],
                              label=name if k == 1 else None)
            colour = line.get_color()
            offset += log[-1]["elapsed_s"] / 60.0
            if k < len(paths) - 1:
                ax.axvline(offset, color=colour, ls=":", lw=0.8)
    for ax, title in zip(axes, ("leave-one-scene-out models", "ablations (hotel, univ)")):
        ax.set_xlabel("minutes trained (one CPU thread)")
        ax.set_ylabel("validation minADE_3 (m)")
        ax.set_title(title + "\ndashed: the first and last runs (validation with simulated windows); later runs thicker", fontsize=9)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
