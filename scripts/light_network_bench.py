"""The node's tick with lighter variants of the shipped default network (docs/results/diag/light_network.md).

Each variant is the shipped default model's configuration with some sizes changed, random weights (the tick's
arithmetic does not depend on their values), exported to ONNX as the shipped ones are, and timed through
``stgnit-bench``'s row (``bench/latency.py: run_row``: one timer tick end to end, both passes, the messages), with
constant velocity in the same run. Usage::

    .venv/bin/python scripts/light_network_bench.py --out docs/results/diag/light_network.json [--n 50,200] [--ticks 60]

writes the JSON and the table of ``docs/results/diag/light_network.md`` (the text after its ``<!-- notes -->`` line kept).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import time
from pathlib import Path

import torch

from stgnit_ros.bench.latency import run_row
from stgnit_ros.config import StgnitConfig
from stgnit_ros.core.model import STGNIT
from stgnit_ros.core.predictor import save_checkpoint
from stgnit_ros.learn.export import export_checkpoint
from stgnit_ros.learn.report_file import write_keeping_notes
from stgnit_ros.weights import weights_dir

#: name -> model settings changed from the shipped default model's
VARIANTS: dict[str, dict[str, int]] = {
    "shipped (v3)": {},
    "edge GRU 16": {"edge_gru_hidden": 16},
    "edge GRU 8": {"edge_gru_hidden": 8},
    "edge GRU 16, Bi-GRU 32": {"edge_gru_hidden": 16, "bigru_hidden": 32},
    "edge GRU 16, Bi-GRU 32, node GRU 32": {"edge_gru_hidden": 16, "bigru_hidden": 32, "gru_hidden": 32},
}


def build(folder: Path) -> dict[str, tuple[Path, int]]:
    """Checkpoint and parameter count of each variant, exported beside it."""
    base = torch.load(weights_dir() / "stgnit_all.pt", map_location="cpu", weights_only=False)
    out = {}
    for k, (name, changes) in enumerate(VARIANTS.items()):
        data = copy.deepcopy(base["config"])
        data["model"].update(changes)
        cfg = StgnitConfig.from_dict(data, checkpoint=True)
        torch.manual_seed(0)
        model = STGNIT(cfg.model)
        if not changes:
            model.load_state_dict(base["state_dict"])
        path = folder / f"variant{k}.pt"
        save_checkpoint(path, model, cfg, {})
        export_checkpoint(path)
        out[name] = (path, sum(p.numel() for p in model.parameters()))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--n", default="50,200")
    parser.add_argument("--ticks", type=int, default=60)
    parser.add_argument("--work", type=Path, default=Path("runs/light_network"))
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    variants = build(args.work)
    rows = []
    for n in (int(x) for x in args.n.split(",")):
        cvm = run_row("cvm", n, True, 1, args.ticks, weights_dir() / "stgnit_all.pt", None, 0.25)
        for name, (path, params) in variants.items():
            r = run_row("stgnit", n, True, 1, args.ticks, path, None, 0.25)
            rows.append({"variant": name, "parameters": params, "n": n, "p50_ms": r.p50_ms, "p99_ms": r.p99_ms,
                         "cvm_p50_ms": cvm.p50_ms, "cvm_p99_ms": cvm.p99_ms, "stage_p50_ms": r.stage_p50_ms,
                         "network_p50_ms": r.model_p50_ms, "obstacle_nodes": r.obstacle_nodes})
            print(f"n={n} {name}: p50 {r.p50_ms:.1f} / p99 {r.p99_ms:.1f} ms (network {r.model_p50_ms:.1f}), CVM {cvm.p50_ms:.1f} / "
                  f"{cvm.p99_ms:.1f}", flush=True)
    machine = {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(), "load_average": os.getloadavg(),
               "time": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "threads": 1, "map": True, "ticks": args.ticks}
    args.out.write_text(json.dumps({"machine": machine, "rows": rows}, indent=1) + "\n")
    write_table(args.out.with_suffix(".md"), args.out, machine, rows)


def write_table(path: Path, source: Path, machine: dict, rows: list[dict]) -> None:
    """The Markdown table of ``rows`` (above the notes of ``path``, which are kept)."""
    load = ", ".join(f"{x:.2f}" for x in machine["load_average"])
    lines = ["# Lighter networks for the node's tick", "",
             f"Source: `{source}` (`scripts/light_network_bench.py`). {machine['cpu']}, {machine['cores']} cores, "
             f"{machine['time']}, load average {load}; one thread, with the map, {machine['ticks']} "
             "ticks per row; p50 / p99 ms of one timer tick end to end; network: both passes' network time, p50.", "",
             "| pedestrians | network | parameters | STGN-IT p50 / p99 | network p50 | CVM p50 / p99 | x CVM (p50 / p99) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['n']} | {r['variant']} | {r['parameters']} | {r['p50_ms']:.1f} / {r['p99_ms']:.1f} | "
                     f"{r['network_p50_ms']:.1f} | {r['cvm_p50_ms']:.1f} / {r['cvm_p99_ms']:.1f} | "
                     f"{r['p50_ms'] / r['cvm_p50_ms']:.1f}x / {r['p99_ms'] / r['cvm_p99_ms']:.1f}x |")
    write_keeping_notes(path, lines)


if __name__ == "__main__":
    main()
