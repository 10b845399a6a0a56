"""The ablations against the full model at the same budget: docs/results/diag/v3_ablations.md from two stgnit-eval files.

The ablations (config/train/ablations.yaml) are trained as the first stage of the leave-one-scene-out recipe; the
full model's first stage is the checkpoint that stage left (evaluated in ``--stage1``), the shipped full model has
both stages (``--shipped``, with the ablations' rows). Usage::

    .venv/bin/python scripts/ablation_table.py --stage1 docs/results/diag/v3_stage1/eth_ucy.json \\
        --shipped docs/results/eth_ucy.json --out docs/results/diag/v3_ablations.md
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stgnit_ros.learn.report_file import write_keeping_notes

ABLATIONS = {"stgnit_wo_code": "w/o code", "stgnit_wo_clu": "w/o clu"}


def table(stage1: dict, shipped: dict) -> list[str]:
    """Markdown rows: per scene and condition, minADE_3/minFDE_3 of each model and each ablation's gap in minADE_3."""
    lines = ["| scene | condition | full, first stage | " + " | ".join(f"{v} | {v}: gap" for v in ABLATIONS.values())
             + " | full, shipped (both stages) |", "|---|---|---|" + "---|---|" * len(ABLATIONS) + "---|"]
    models = shipped["models"]
    for scene in ("hotel", "univ"):
        for cond in ("f", "p"):
            base = stage1["models"]["stgnit"][cond][scene]
            cells = [f"{base['ade']:.3f}/{base['fde']:.3f}"]
            for m in ABLATIONS:
                r = models[m][cond][scene]
                cells += [f"{r['ade']:.3f}/{r['fde']:.3f}", f"{100 * (r['ade'] / base['ade'] - 1):+.1f} %"]
            full = models["stgnit"][cond][scene]
            cells.append(f"{full['ade']:.3f}/{full['fde']:.3f}")
            lines.append(f"| {scene} | `{cond}` | " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--stage1", type=Path, required=True)
    parser.add_argument("--shipped", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    rows = table(json.loads(args.stage1.read_text()), json.loads(args.shipped.read_text()))
    head = ["# The v3 ablations at the full model's budget", "",
            f"Source: `{args.stage1}` (the full model's first stage), `{args.shipped}` (the ablations, the shipped full "
            "model); `scripts/ablation_table.py`. minADE_3/minFDE_3 in metres, full pipeline (two passes, stop layer "
            "where the scene has a map); gap: the ablation's minADE_3 against the full model's first stage, both 22 "
            "minutes from scratch with the same recipe.", ""]
    write_keeping_notes(args.out, head + rows)


if __name__ == "__main__":
    main()
