"""``stgnit-scenarios``: walkers heading straight at a wall or a column, in a map given to the predictor.

A robot's planner must not be told that people walk through walls. Each
scenario places pedestrians walking at constant speed towards an obstacle, so
that constant velocity predicts them through it, and measures the share of
predicted points (every mode, every future step) at or beyond the obstacle's
near face (wall) or inside it (column), for STGN-IT with obstacle nodes, its
network's own second pass without the stop layer ("learned only"), its first
pass (no obstacle nodes) and constant velocity (CVM).

Example::

    stgnit-scenarios --out docs/results/scenarios.json            # the shipped default model
    stgnit-scenarios --model runs/stgnit_all/best.pt

The scenes and their scoring: :mod:`stgnit_ros.learn.scenarios`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.learn.scenarios import blocked_shares, scenarios


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, default=None, help="checkpoint (default: the shipped stgnit_all.pt)")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--out", type=Path, default=None, help="write the shares as JSON here")
    args = parser.parse_args(argv)
    from stgnit_ros.weights import default_model_path

    path = args.model or default_model_path()
    shares = blocked_shares(TwoPassPredictor.load(path), scenarios(args.seeds))
    print(f"model {path}: share of predicted points at or beyond the obstacle")
    print("| scenario | STGN-IT | learned only (no stop layer) | first pass only | CVM | obstacle nodes per scene |")
    print("|---|---|---|---|---|---|")
    for name, row in shares.items():
        print(f"| {name} | {100 * row['stgnit']:.1f} % | {100 * row['stgnit_learned']:.1f} % | {100 * row['stgnit_first_pass']:.1f} % | "
              f"{100 * row['cvm']:.1f} % | {row['obstacle_nodes']:.1f} |")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"model": str(path), "seeds": args.seeds, "shares": shares}, indent=2))


if __name__ == "__main__":
    main()
