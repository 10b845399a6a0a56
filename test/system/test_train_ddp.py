"""Data-parallel training (DDP, gloo on CPU): two processes, each on its share of every global batch, stay in
step with one process on the whole batch (``stgnit_ros.learn.training.batch_loss`` and ``stgnit_ros.learn.parallel.Parallel``)."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from torch.nn.parallel import DistributedDataParallel as DDP

from stgnit_ros.config import ModelConfig, ObstacleConfig, OrderingConfig
from stgnit_ros.core.history import observed_mask, prediction_condition
from stgnit_ros.core.model import STGNIT
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.data.eth_ucy import Window
from stgnit_ros.data.samples import TrainingSamples, two_pass_scenes
from stgnit_ros.learn.parallel import Parallel
from stgnit_ros.learn.training import batch_loss
from test.conftest import walking_scene

#: Global batch of each optimiser step: 7 does not divide between 2 processes (shares of 4 and 3).
GLOBAL_BATCHES = (8, 7, 8)
MODEL = ModelConfig(gru_hidden=16, bigru_hidden=16, mlp_hidden=16)


def synthetic_windows(count: int = 24) -> list[Window]:
    """Walkers with gaps; every other window has a map of pillars (so the second pass trains on obstacle nodes)."""
    occ = np.zeros((200, 200), dtype=bool)  # 0.1 m cells from (-10, -10)
    for r in range(4, 200, 12):
        for c in range(4, 200, 12):
            occ[r : r + 3, c : c + 3] = True
    grid = OccupancyMap(occ, 0.1, np.array([-10.0, -10.0]), "map")
    out = []
    for s in range(count):
        hist, fut = walking_scene(3 + s % 5, seed=50 + s, gap_prob=0.25)
        predict = prediction_condition(hist)
        scored = predict & observed_mask(fut).all(axis=0)
        out.append(Window(hist, fut, predict, scored, np.arange(hist.shape[1]), s, "synthetic", grid if s % 2 else None))
    return out


def run_steps(par: Parallel) -> tuple[dict[str, torch.Tensor], list[float]]:
    """One optimiser step of ``batch_loss`` (two passes, rotation, mirror and scale augmentation, the obstacle penalty)
    per global batch of ``GLOBAL_BATCHES`` windows, this process taking its share; returns the parameters and the
    global loss of each step."""
    torch.manual_seed(0)
    model = STGNIT(MODEL)
    net = DDP(model, find_unused_parameters=True) if par.world > 1 else model
    # SGD: its step is linear in the gradient. Adam's is not: a gradient that is zero by construction, e.g. the
    # mode scorer's last bias (the softmax over modes ignores a shift), is float round-off that Adam turns into
    # steps of +-lr, different in every summation order.
    opt = torch.optim.SGD(model.parameters(), lr=0.05, momentum=0.9)
    samples = TrainingSamples(synthetic_windows(), OrderingConfig(), ObstacleConfig())
    rng = np.random.default_rng(0)  # the augmentation of the global batch: the same draws on every rank
    losses = []
    start = 0
    for size in GLOBAL_BATCHES:
        chosen = np.arange(start, start + size) % len(samples)
        start += size
        idx = [int(i) for i in par.shard(chosen)]
        loss, parts = batch_loss(net, samples, idx, "cpu", MODEL.mode_loss_weight, par, rng, two_pass=True, scale_max=1.3,
                                 obstacle=(1.0, 0.5, 3))
        assert "obstacle" in parts
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        opt.step()
        losses.append(par.sum([float(loss.detach()) / par.world])[0])
    return {k: v.detach().clone() for k, v in model.state_dict().items()}, losses


def _worker(rank: int, world: int, port: int, out_dir: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE=str(world), RANK=str(rank), LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    par = Parallel.from_env()
    assert (par.rank, par.world) == (rank, world)
    try:
        state, losses = run_steps(par)
        torch.save({"state": state, "losses": losses}, Path(out_dir) / f"rank{rank}.pt")
    finally:
        dist.destroy_process_group()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_windows_train_a_second_pass() -> None:
    torch.manual_seed(0)
    samples = TrainingSamples(synthetic_windows(), OrderingConfig(), ObstacleConfig())
    scenes = two_pass_scenes(STGNIT(MODEL), samples, list(range(GLOBAL_BATCHES[0])), "cpu")
    assert sum(bool(s.is_obstacle.any()) for s in scenes) >= 2  # obstacle nodes from the model's own first pass


def test_two_gloo_processes_stay_in_step_with_one(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    single, single_losses = run_steps(Parallel())
    mp.spawn(_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True)
    ranks = [torch.load(tmp_path / f"rank{r}.pt") for r in range(2)]
    torch.manual_seed(0)
    init = STGNIT(MODEL).state_dict()
    moved = 0.0
    for name, value in single.items():
        for r, got in enumerate(ranks):
            torch.testing.assert_close(got["state"][name], value, atol=1e-5, rtol=0, msg=f"rank {r}: {name}")
        moved = max(moved, float((value - init[name]).abs().max()))
    assert moved > 1e-3  # the steps did change the parameters
    for got in ranks:
        np.testing.assert_allclose(got["losses"], single_losses, atol=1e-5, rtol=0)


def test_augmentation_switches_are_honoured() -> None:
    """Rotation and mirror off and no scale: the augmented loss is the plain one; a scale alone changes it."""
    torch.manual_seed(0)
    model = STGNIT(MODEL)
    samples = TrainingSamples(synthetic_windows(8), OrderingConfig(), ObstacleConfig())
    idx, par = list(range(8)), Parallel()

    def loss(rng: np.random.Generator | None, **switches: float) -> float:
        return float(batch_loss(model, samples, idx, "cpu", MODEL.mode_loss_weight, par, rng, two_pass=False, **switches)[0])

    plain = loss(None)
    assert loss(np.random.default_rng(1), rotate=False, flip=False) == plain
    assert loss(np.random.default_rng(1), rotate=False, flip=False, scale_max=1.5) != plain
    assert loss(np.random.default_rng(1), rotate=True, flip=False) != plain
