"""Training throughput (samples/s) of ``stgnit-train``'s step on a leave-one-scene-out split.

Usage::

    .venv/bin/python scripts/train_throughput.py --scene hotel --steps 60            # one process
    OMP_NUM_THREADS=1 .venv/bin/torchrun --nproc_per_node 2 scripts/train_throughput.py --scene hotel --steps 60

Times ``--steps`` optimiser steps of global batches of 16 scenes (after ``--warmup`` steps and
after the scene graphs of those batches are cached, as from the second epoch on): the two-pass
batch, augmentation, forward, backward and step, exactly as ``learn/training.py`` runs them. Prints
one JSON line (rank 0) with samples/s over all processes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel as DDP

from stgnit_ros.core.model import STGNIT
from stgnit_ros.data.samples import TrainingSamples
from stgnit_ros.learn.parallel import Parallel
from stgnit_ros.learn.recipe import load_config
from stgnit_ros.learn.training import batch_loss, training_recordings, training_windows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default="hotel")
    parser.add_argument("--dataset", default="eth_ucy+sim")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--data-root", type=Path, default=Path("../shared/data"))
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args()
    par = Parallel.from_env()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    cfg, tcfg = load_config(Path("config/train.yaml"), args.overrides)
    recs = training_recordings(args.dataset, args.data_root, args.scene, "train", Path("runs/sim_cache"))
    samples = TrainingSamples(training_windows(recs, tcfg.mode, tcfg.sim_window_stride, tcfg.sim_sensor_view), cfg.ordering, cfg.obstacles)
    rng = np.random.default_rng(0)
    order = rng.permutation(len(samples))
    total = args.warmup + args.steps
    for i in order[: total * tcfg.batch_size]:
        samples.inputs(int(i))  # cached, as from the second epoch on
    model = STGNIT(cfg.model)
    net = DDP(model, find_unused_parameters=True) if par.world > 1 else model
    opt = torch.optim.Adam(model.parameters(), lr=tcfg.lr)
    weight = cfg.model.mode_loss_weight if cfg.model.mode_head else 0.0
    t0 = 0.0
    for k in range(total):
        if k == args.warmup:
            t0 = time.perf_counter()
        idx = [int(i) for i in par.shard(order[k * tcfg.batch_size : (k + 1) * tcfg.batch_size])]
        loss, _ = batch_loss(net, samples, idx, "cpu", weight, par, rng, tcfg.two_pass)
        opt.zero_grad()
        loss.backward()
        opt.step()
    seconds = par.sum([time.perf_counter() - t0])[0] / par.world
    if par.rank == 0:
        print(json.dumps({"scene": args.scene, "dataset": args.dataset, "processes": par.world, "threads": args.threads,
                          "steps": args.steps, "samples_per_s": args.steps * tcfg.batch_size / seconds,
                          "overrides": args.overrides}))


if __name__ == "__main__":
    main()
