"""Data-parallel training (DDP, gloo on CPU): two processes of the real training entry point
(``stgnit_ros.learn.training.train``, what ``stgnit-train`` runs under ``torchrun``), each on its share of every
global batch, train as one process on the whole batch."""

from __future__ import annotations

import json
import os
import socket
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from stgnit_ros.config import ModelConfig, ObstacleConfig, OrderingConfig, StgnitConfig
from stgnit_ros.core.history import observed_mask, prediction_condition
from stgnit_ros.core.model import STGNIT
from stgnit_ros.core.obstacles import OccupancyMap
from stgnit_ros.data.eth_ucy import Window
from stgnit_ros.data.samples import TrainingSamples, two_pass_scenes
from stgnit_ros.learn.parallel import Parallel
from stgnit_ros.learn.recipe import load_config
from stgnit_ros.learn.training import batch_loss, train
from test.conftest import walking_scene

REPO = Path(__file__).resolve().parents[2]
MODEL = ModelConfig(gru_hidden=16, bigru_hidden=16, mlp_hidden=16)


def synthetic_windows(count: int = 24, first_seed: int = 50) -> list[Window]:
    """Walkers with gaps; every other window has a map of pillars (so the second pass trains on obstacle nodes)."""
    occ = np.zeros((200, 200), dtype=bool)  # 0.1 m cells from (-10, -10)
    for r in range(4, 200, 12):
        for c in range(4, 200, 12):
            occ[r : r + 3, c : c + 3] = True
    grid = OccupancyMap(occ, 0.1, np.array([-10.0, -10.0]), "map")
    out = []
    for s in range(count):
        hist, fut = walking_scene(3 + s % 5, seed=first_seed + s, gap_prob=0.25)
        predict = prediction_condition(hist)
        scored = predict & observed_mask(fut).all(axis=0)
        out.append(Window(hist, fut, predict, scored, np.arange(hist.shape[1]), s, "synthetic", grid if s % 2 else None))
    return out


#: The shipped recipe (config/train.yaml: Adam, moving average of the weights, rotation and mirror, two passes), small:
#: 16-wide layers, a global batch of 7 (shares of 4 and 3), 3 steps in each of 2 epochs (the per-epoch draws and
#: the schedule), the epochs schedule (the time one follows each machine's clock), and the options the shipped
#: recipe leaves off that draw per sample: extra history gaps, jitter, scale.
RECIPE = ["model.gru_hidden=16", "model.bigru_hidden=16", "model.mlp_hidden=16", "train.batch_size=7", "train.epochs=2",
          "train.max_steps_per_epoch=3", "train.lr_schedule=epochs", "train.threads=1", "train.max_minutes=60",
          "train.augment_gap_prob=0.3", "train.augment_jitter=0.02", "train.augment_scale=1.3"]
#: The mode scorer's output bias is one number added to every mode's logit: the softmax over modes ignores it, so its
#: gradient is zero up to round-off, which Adam turns into steps of +-lr that differ with the summation order. It is
#: left out of the comparison of weights; the models' outputs (probabilities included) are compared instead.
SHIFT_ONLY = {"ModeScorer.net.2.bias"}


def mode_common(name: str, value: torch.Tensor, t_pred: int) -> torch.Tensor:
    """A mask of the mode scorer's weights that act alike on every mode: the first layer's bias and its columns for the
    node's pooled decoder state (the same input for all K modes). Where a hidden unit's slope is the same for all K
    modes their gradients cancel over the softmax up to round-off, and Adam's first steps turn that into steps of
    up to +-lr that differ with the summation order (seen with the agent frame: 115 of 3584 weights, up to 5e-5, the
    moving average within 1e-6). They are compared in the moving average, and through the outputs; the mode-specific
    columns (the displacements) everywhere."""
    mask = torch.zeros_like(value, dtype=torch.bool)
    if name == "ModeScorer.net.0.bias":
        mask[:] = True
    elif name == "ModeScorer.net.0.weight":
        mask[:, : value.shape[1] - 2 * t_pred] = True  # then each mode's 2 x t_pred displacements
    return mask


def run_training(out_dir: Path) -> None:
    """``stgnit_ros.learn.training.train`` (what ``stgnit-train`` calls) on the synthetic windows, as this process
    (one, or a rank of ``WORLD_SIZE``)."""
    cfg, tcfg = load_config(REPO / "config" / "train.yaml", RECIPE)
    assert tcfg.ema_decay > 0 and tcfg.augment_rotate and tcfg.two_pass  # the shipped recipe's switches
    train(cfg, tcfg, None, out_dir, out_dir, progress=False, windows=(synthetic_windows(24), synthetic_windows(8, first_seed=90)))


def _train_worker(rank: int, world: int, port: int, out_dir: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE=str(world), RANK=str(rank), LOCAL_RANK=str(rank))
    try:
        run_training(Path(out_dir))
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_windows_train_a_second_pass() -> None:
    torch.manual_seed(0)
    samples = TrainingSamples(synthetic_windows(), OrderingConfig(), ObstacleConfig())
    scenes = two_pass_scenes(STGNIT(MODEL), samples, list(range(8)), "cpu")
    assert sum(bool(s.is_obstacle.any()) for s in scenes) >= 2  # obstacle nodes from the model's own first pass


def outputs(state: dict[str, torch.Tensor], cfg_dict: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """Paths and mode probabilities of the checkpoint's model on 8 held-out windows (first pass)."""
    from stgnit_ros.core.graph import collate

    model = STGNIT(StgnitConfig.from_dict(cfg_dict).model)
    model.load_state_dict(state)
    model.eval()
    samples = TrainingSamples(synthetic_windows(8, first_seed=200), OrderingConfig(), ObstacleConfig())
    with torch.no_grad():
        paths, logits = model(collate([samples[i] for i in range(len(samples))]))
    return paths, torch.softmax(logits, dim=1)


def test_two_gloo_processes_train_as_one(tmp_path: Path, monkeypatch) -> None:
    """The real entry point (``train``: Adam, the moving average, the shipped augmentations plus gaps, jitter and scale,
    two epochs): two gloo processes, each on its share of every global batch, end with the weights, moving average,
    validation figures and outputs of one process on the whole batch. Catches a rank drawing its own augmentation
    (e.g. the gaps seeded per rank: 2.97 against 2.98 validation minADE after 6 steps), a loss not normalised by the
    global count, and shares that skip or repeat a window."""
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    run_training(tmp_path / "one")
    mp.spawn(_train_worker, args=(2, _free_port(), str(tmp_path / "two")), nprocs=2, join=True)
    one, two = (torch.load(tmp_path / d / "last.pt", weights_only=False) for d in ("one", "two"))
    assert one["meta"]["processes"] == 1 and two["meta"]["processes"] == 2
    torch.manual_seed(0)
    model_cfg = StgnitConfig.from_dict(one["config"]).model
    init = STGNIT(model_cfg).state_dict()
    moved = 0.0
    for key in ("state_dict", "ema_state_dict"):  # the moving average (validated, shipped) and the weights themselves
        for name, value in one[key].items():
            if name in SHIFT_ONLY:
                continue
            keep = ~mode_common(name, value, model_cfg.t_pred) if key == "state_dict" else torch.ones_like(value, dtype=torch.bool)
            torch.testing.assert_close(two[key][name][keep], value[keep], atol=2e-5, rtol=0, msg=f"{key}: {name}")
            moved = max(moved, float((one["state_dict"][name] - init[name]).abs().max()))
    assert moved > 1e-3  # the steps did change the weights
    for key in ("state_dict", "ema_state_dict"):
        for a, b in zip(outputs(one[key], one["config"]), outputs(two[key], two["config"])):
            torch.testing.assert_close(b, a, atol=2e-5, rtol=0)
    logs = [[json.loads(line) for line in (tmp_path / d / "log.jsonl").read_text().splitlines()] for d in ("one", "two")]
    assert len(logs[0]) == len(logs[1]) == 2
    for a, b in zip(*logs):
        assert abs(a["val_ade"] - b["val_ade"]) < 1e-5 and abs(a["val_ade1"] - b["val_ade1"]) < 1e-5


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
