"""Score the v3 screen's runs (scripts/v3_screen.sh) and write docs/results/diag/v3_screen.md's table.

Each run's ``best.pt`` is scored on the validation windows of hotel's leave-one-scene-out split (the other
recordings' validation parts: nothing of hotel, and nothing the run trained on), conditions ``p`` and
``p+jitter``, learned only (two passes with obstacle nodes, no stop layer), against CVM, CVM-3, LSCV and
LSCV-3 (the fan angle: CVM-3's on hotel's training split, 16 degrees) on the same windows.

    .venv/bin/python scripts/v3_screen_eval.py runs/v3_screen --out docs/results/diag/v3_screen
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from stgnit_ros.core.metrics import ErrorTally, min_ade_fde
from stgnit_ros.core.predictor import TwoPassPredictor
from stgnit_ros.data.eth_ucy import default_data_root, load_split
from stgnit_ros.learn.evaluation import baseline_paths, condition_windows, obstacle_nodes
from stgnit_ros.learn.report_file import write_keeping_notes

CONDS = ("p", "p+jitter")
ANGLE = np.deg2rad(16.0)


def score(tallies: dict, name: str, w, paths: np.ndarray) -> None:
    m = w.scored
    ade, fde = min_ade_fde(paths[:, :, m], w.future[:, m])
    a1, f1 = min_ade_fde(paths[:, :, m], w.future[:, m], k=1)
    tallies.setdefault(name, (ErrorTally(), ErrorTally()))
    tallies[name][0].add(ade, fde)
    tallies[name][1].add(a1, f1)


def figures(tallies: dict) -> dict:
    return {k: {"ade": t.ade, "fde": t.fde, "ade1": t1.ade, "fde1": t1.fde, "n": t.n} for k, (t, t1) in tallies.items()}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("runs", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    recs = load_split(default_data_root(), "hotel", "val")
    wins = {c: [w for r in recs for w in condition_windows(r, c)] for c in CONDS}
    base_file = args.out / "baselines.json"
    if base_file.exists():
        base = json.loads(base_file.read_text())
    else:
        base = {}
        for c, ws in wins.items():
            tallies: dict = {}
            for w in ws:
                for name, paths in baseline_paths(w, ANGLE).items():
                    score(tallies, name, w, paths)
            base[c] = figures(tallies)
        base_file.write_text(json.dumps(base, indent=2))
    results = {}
    for run in sorted(p for p in args.runs.iterdir() if (p / "best.pt").exists() and (p / "summary.json").exists()):
        out_file = args.out / f"{run.name}.eval.json"
        if out_file.exists():
            results[run.name] = json.loads(out_file.read_text())
            continue
        pred = TwoPassPredictor.load(run / "best.pt").without_stop_layer()
        summary = json.loads((run / "summary.json").read_text())
        res = {"minutes": summary["minutes"], "best_val_ade": summary["best_val_ade"], "epochs": summary["epochs"]}
        for c, ws in wins.items():
            nodes = obstacle_nodes(pred, ws, use_obstacles=True)
            preds = pred.predict_many([w.history for w in ws], nodes, [w.predict for w in ws])
            tallies: dict = {}
            for w, p in zip(ws, preds):
                score(tallies, "stgnit", w, p.paths)
            res[c] = figures(tallies)["stgnit"]
        out_file.write_text(json.dumps(res, indent=2))
        results[run.name] = res
        print(run.name, json.dumps(res), flush=True)
    for done in sorted(args.out.glob("*.eval.json")):  # arms scored earlier, whose runs are gone: still in the table
        results.setdefault(done.name[: -len(".eval.json")], json.loads(done.read_text()))
    write_table(args.out.parent / "v3_screen.md", dict(sorted(results.items())), base)


def write_table(path: Path, results: dict, base: dict) -> None:
    arms: dict[str, list[str]] = {}
    for name in results:
        arms.setdefault(name.rsplit("_s", 1)[0], []).append(name)
    lines = [
        "# STGN-IT v3 screen",
        "",
        "Fixed protocol (`scripts/v3_screen.sh`, scored by `scripts/v3_screen_eval.py`): each arm trained from scratch on",
        "hotel's leave-one-scene-out training split (ETH/UCY only, condition `p`, `config/train.yaml` otherwise) for",
        "the same 360 optimiser steps (3 x 120 batches of 16, cosine rate 1e-3 -> 5e-5, no moving average; arms named",
        "`*_720`: 720 steps, 6 x 120, to see which gaps close with budget), one",
        "thread, nice 15, CPU shared with other jobs (so minutes vary with load; steps do not). Scored on the",
        "validation windows of that split (the other recordings' validation parts, 777 `p` windows), learned only",
        "(two passes with obstacle nodes, no stop layer); `p+jitter`: the same windows with 5 cm Gaussian noise on",
        "every observed history position (seeded). Baselines on the same windows; fan angle 16 deg (CVM-3's on",
        "hotel's training split). minADE_3/minFDE_3 and ADE_1/FDE_1 (first published path) in metres; ratio columns",
        "are minADE_3 / CVM-3's and ADE_1 / CV's (`p`), minADE_3 / LSCV-3's and ADE_1 / LSCV's (`p+jitter`).",
        "",
        "| arm | seed | p minADE_3/minFDE_3 | p ADE_1/FDE_1 | p+jitter minADE_3/minFDE_3 | p+jitter ADE_1/FDE_1 | "
        "p: x CVM-3 / x CV | p+jitter: x LSCV-3 / x LSCV | minutes |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    bp, bj = base["p"], base["p+jitter"]
    for arm, names in arms.items():
        for name in sorted(names):
            r = results[name]
            p, j = r["p"], r["p+jitter"]
            lines.append(
                f"| {arm} | {name.rsplit('_s', 1)[1]} | {p['ade']:.3f}/{p['fde']:.3f} | {p['ade1']:.3f}/{p['fde1']:.3f} | "
                f"{j['ade']:.3f}/{j['fde']:.3f} | {j['ade1']:.3f}/{j['fde1']:.3f} | "
                f"{p['ade'] / bp['cvm3']['ade']:.3f} / {p['ade1'] / bp['cvm']['ade1']:.3f} | "
                f"{j['ade'] / bj['lscv3']['ade']:.3f} / {j['ade1'] / bj['lscv']['ade1']:.3f} | {r['minutes']:.1f} |"
            )
        if len(names) > 1:
            mean = {c: {k: float(np.mean([results[n][c][k] for n in names])) for k in ("ade", "fde", "ade1", "fde1")} for c in CONDS}
            p, j = mean["p"], mean["p+jitter"]
            lines.append(
                f"| **{arm}** | mean | **{p['ade']:.3f}**/{p['fde']:.3f} | **{p['ade1']:.3f}**/{p['fde1']:.3f} | "
                f"**{j['ade']:.3f}**/{j['fde']:.3f} | **{j['ade1']:.3f}**/{j['fde1']:.3f} | "
                f"{p['ade'] / bp['cvm3']['ade']:.3f} / {p['ade1'] / bp['cvm']['ade1']:.3f} | "
                f"{j['ade'] / bj['lscv3']['ade']:.3f} / {j['ade1'] / bj['lscv']['ade1']:.3f} | |"
            )
    lines += ["", "Baselines on the same windows:", "",
              "| baseline | p minADE_3/minFDE_3 | p ADE_1/FDE_1 | p+jitter minADE_3/minFDE_3 | p+jitter ADE_1/FDE_1 |",
              "|---|---|---|---|---|"]
    for name in ("cvm", "cvm3", "lscv", "lscv3", "cvm_smooth", "cvm3_smooth"):
        if name not in bp:
            continue
        p, j = bp[name], bj[name]
        lines.append(f"| {name} | {p['ade']:.3f}/{p['fde']:.3f} | {p['ade1']:.3f}/{p['fde1']:.3f} | {j['ade']:.3f}/{j['fde']:.3f} | "
                     f"{j['ade1']:.3f}/{j['fde1']:.3f} |")
    lines.append(f"\nScored pedestrians: {bp['cvm']['n']} per condition.")
    write_keeping_notes(path, lines)


if __name__ == "__main__":
    main()
