"""Training curves of the shipped weights: validation minADE_3 against minutes trained.

Usage: .venv/bin/python scripts/plot_training_curves.py [OUT.png]   (default docs/results/training_curves.png)

Round 1 (ETH/UCY + simulated scenes) from ``docs/results/v2_stage1_logs/``, round 2 (warm start,
ETH/UCY alone) from ``stgnit_ros/weights/*.log.jsonl``, drawn end to end on one time axis. The two
rounds validate on different windows (round 1's include simulated ones), so the curve jumps at
the boundary (dotted line); within a round the figures compare.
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


def _log(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs/results/training_curves.png"
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=False)
    for name in NAMES:
        first = ROOT / f"docs/results/v2_stage1_logs/stgnit_{name}.log.jsonl"
        second = ROOT / f"stgnit_ros/weights/stgnit_{name}.log.jsonl"
        if not (first.exists() and second.exists()):
            continue
        r1, r2 = _log(first), _log(second)
        offset = r1[-1]["elapsed_s"] / 60.0
        ax = axes[0] if not name.startswith("wo_") else axes[1]
        (line,) = ax.plot([r["elapsed_s"] / 60.0 for r in r1], [r["val_ade"] for r in r1], "--", alpha=0.6)
        ax.plot([offset + r["elapsed_s"] / 60.0 for r in r2], [r["val_ade"] for r in r2], "-", color=line.get_color(), label=name)
        ax.axvline(offset, color=line.get_color(), ls=":", lw=0.8)
    for ax, title in zip(axes, ("leave-one-scene-out models", "ablations (hotel, univ)")):
        ax.set_xlabel("minutes trained (one CPU thread)")
        ax.set_ylabel("validation minADE_3 (m)")
        ax.set_title(title + ": dashed round 1, solid round 2")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
