"""Training STGN-IT: the training windows, the loss of one batch, the validation loss and the train loop.

Data-parallel (DDP, gloo on CPU) under ``torchrun``: every process draws the same
global batch and takes its share; the loss is normalised by the global count of
scored pedestrians, so the processes stay in step with one process on the same
global batch (``--nnodes`` for several machines works the same way).

:func:`train` writes ``OUT/best.pt`` (lowest validation minADE_3), ``OUT/last.pt``
(for ``resume``) and ``OUT/log.jsonl`` (one line per epoch: losses, time). With
``train.ema_decay`` > 0 the moving average of the weights is what is validated and
written to ``best.pt``; ``last.pt`` holds the weights and their average.

``resume`` continues a run (weights, their average, optimiser, schedule, best validation loss, minutes).
``init`` warm-starts a new run from another run's weights only (a fresh optimiser,
learning-rate schedule, budget and best-so-far), e.g. to fine-tune on a different data mix,
where the old run's best validation loss would not be comparable; it is recorded in the
checkpoint's ``meta["init"]``.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel as DDP
from tqdm import tqdm

from stgnit_ros.config import StgnitConfig, TrainConfig
from stgnit_ros.core.graph import collate
from stgnit_ros.core.model import STGNIT, best_of_k_ade_loss, stgnit_loss
from stgnit_ros.data.eth_ucy import load_split, windows
from stgnit_ros.data.samples import TrainingSamples, augment_batch, two_pass_scenes
from stgnit_ros.learn.parallel import Parallel


def training_windows(recs: list, mode: str, sim_stride: int = 1, sim_sensor_view: bool = False) -> list:
    """Every window of ``recs`` under condition ``mode``; of simulated recordings (``sim_*``) every
    ``sim_stride``-th, and with ``sim_sensor_view`` also every ``sim_stride``-th under ``p-c`` (the sensor's view)."""
    out = []
    for rec in recs:
        if not rec.name.startswith("sim_"):
            out.extend(windows(rec, mode))
            continue
        for cond in [mode, "p-c"] if sim_sensor_view and mode != "p-c" else [mode]:
            out.extend(windows(rec, cond)[::sim_stride])
    return out


def training_recordings(dataset: str, data_root: Path, test_scene: str | None, part: str, cache_dir: Path | None = None) -> list:
    """Training (``part='train'``) or validation (``'val'``) recordings of a dataset.

    ``eth_ucy``: leave-one-scene-out splits (``test_scene`` None = every recording).
    ``sim``: the simulated scenes (``data/sim_dataset.py``; their own seeds per split).
    ``eth_ucy+sim``: both (the default model: ETH/UCY and scenes with obstacles in the way).
    """
    recs: list = []
    for name in dataset.split("+"):
        if name == "sim":
            from stgnit_ros.data.sim_dataset import load_simulated

            recs.extend(load_simulated(part, cache_dir=cache_dir))
        elif name == "eth_ucy":
            recs.extend(load_split(data_root, test_scene, part))
        else:
            raise ValueError(f"unknown dataset {name!r} (eth_ucy, sim, eth_ucy+sim)")
    return recs


def batch_loss(
    model: torch.nn.Module, samples: TrainingSamples, indices: list[int], device: str, mode_weight: float,
    par: Parallel, rng: np.random.Generator | None, two_pass: bool, expected_weight: float = 0.0,
    expected_detach: bool = False, guess_mode: int | None = None, guess_weight: float = 1.0,
    rotate: bool = True, flip: bool = True, scale_max: float = 1.0, obstacle: tuple[float, float, int] | None = None,
    winner: str = "ade",
) -> tuple[torch.Tensor, dict[str, float]]:
    """Loss of this rank's ``indices`` of one global batch, normalised by the global count of scored
    pedestrians (so the gradients averaged by DDP equal one process's on the whole batch).

    ``rng``: draws the augmentation of the whole global batch (same on every rank); None = no augmentation.
    ``rotate``, ``flip``: which of the two to draw; ``scale_max`` > 1: each scene also scaled by a factor
    drawn log-uniformly from ``[1 / scale_max, scale_max]``. ``obstacle``: the obstacle penalty's
    ``(weight, radius, substeps)`` (:func:`core.model.stgnit_loss`; None or weight 0 = off).
    """
    net = model.module if isinstance(model, DDP) else model
    scenes = two_pass_scenes(net, samples, indices, device) if two_pass else [samples[i] for i in indices]
    batch = collate(scenes)
    if rng is not None:
        n_global = round(par.sum([float(len(indices))])[0])  # shares differ by one when the batch does not divide evenly
        angles, flips = rng.uniform(0, 2 * np.pi, n_global) * rotate, (rng.random(n_global) < 0.5) & flip
        scales = par.shard(np.exp(rng.uniform(-np.log(scale_max), np.log(scale_max), n_global))) if scale_max > 1 else None
        batch = augment_batch(batch, par.shard(angles), par.shard(flips), scales)
    batch = batch.to(device)
    count = par.sum([float(batch.future_mask.sum())])[0]
    pred, logits = model(batch)
    penalty = {}
    if obstacle is not None:
        penalty = {"obstacle_weight": obstacle[0], "obstacle_radius": obstacle[1], "obstacle_substeps": obstacle[2]}
    loss, parts = stgnit_loss(pred, logits, batch, mode_weight, normaliser=max(count, 1.0), expected_weight=expected_weight,
                               expected_detach=expected_detach, guess_mode=guess_mode, guess_weight=guess_weight,
                               winner=winner, **penalty)
    return loss * par.world, parts


def evaluate_loss(model: STGNIT, samples: TrainingSamples, batch_size: int, device: str, par: Parallel | None = None,
                  two_pass: bool = True) -> tuple[float, float]:
    """Pedestrian-weighted ``(minADE_K of the K modes, ADE of the lead path)`` over ``samples`` as at
    inference (two passes, no augmentation; the lead path is the one :func:`core.predictor.rank_modes`
    publishes first: the single guess, else the most probable mode); with several ranks each takes a
    share and the figures are their total."""
    par = par or Parallel()
    model.eval()
    total, lead_total, count = 0.0, 0.0, 0.0
    idx = par.shard(np.arange(len(samples)))
    guess = model.config.guess_mode
    with torch.no_grad():
        for lo in range(0, len(idx), batch_size):
            chosen = [int(i) for i in idx[lo : lo + batch_size]]
            scenes = two_pass_scenes(model, samples, chosen, device) if two_pass else [samples[i] for i in chosen]
            batch = collate(scenes).to(device)
            n = float(batch.future_mask.sum())
            if n:
                pred, logits = model(batch)
                total += float(best_of_k_ade_loss(pred, batch)) * n
                if guess is not None:
                    lead_path = pred[:, guess : guess + 1]
                else:  # the most probable mode of each node
                    lead_path = torch.take_along_dim(pred, logits.argmax(dim=1)[:, None, None, :, None], dim=1)
                lead_total += float(best_of_k_ade_loss(lead_path, batch)) * n
                count += n
    model.train()
    total, lead_total, count = par.sum([total, lead_total, count])
    return total / max(count, 1.0), lead_total / max(count, 1.0)


def train(
    cfg: StgnitConfig,
    tcfg: TrainConfig,
    test_scene: str | None,
    out_dir: Path,
    data_root: Path,
    resume: bool = False,
    progress: bool = True,
    dataset: str = "eth_ucy",
    cache_dir: Path | None = None,
    init: Path | None = None,
    windows: tuple[list, list] | None = None,
    recipe: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train one model; returns a summary (best validation loss, epochs, minutes, samples/s).

    ``recipe``: the resolved training recipe this run is part of (``learn/recipe.py``), stored in every checkpoint
    as ``meta["recipe"]``.

    ``windows``: ``(train, validation)`` windows to train on instead of those of ``dataset`` (tests, other data).

    Under ``torchrun --nproc_per_node N`` (gloo) the N processes split every global batch of
    ``batch_size`` scenes, stay in step (DDP) and rank 0 writes the checkpoints and the log.
    """
    par = Parallel.from_env()
    torch.manual_seed(tcfg.seed)
    np.random.seed(tcfg.seed)
    torch.set_num_threads(tcfg.threads)
    lead = par.rank == 0
    out_dir.mkdir(parents=True, exist_ok=True)
    stride = tcfg.sim_window_stride
    sensor = tcfg.sim_sensor_view
    if windows is not None:
        train_w, val_w = windows
    else:
        train_w = training_windows(training_recordings(dataset, data_root, test_scene, "train", cache_dir), tcfg.mode, stride, sensor)
        val_w = training_windows(training_recordings(dataset, data_root, test_scene, "val", cache_dir), tcfg.mode, stride, sensor)
    smoothing = (cfg.model.smooth_accel, cfg.model.smooth_deadband) if cfg.model.smooth_history else None
    train_set = TrainingSamples(train_w, cfg.ordering, cfg.obstacles, gap_prob=tcfg.augment_gap_prob, seed=tcfg.seed,
                                 jitter=tcfg.augment_jitter, smoothing=smoothing)
    val_set = TrainingSamples(val_w, cfg.ordering, cfg.obstacles, smoothing=smoothing)
    model = STGNIT(cfg.model).to(tcfg.device)
    net = DDP(model, find_unused_parameters=True) if par.world > 1 else model
    opt = torch.optim.Adam(model.parameters(), lr=tcfg.lr)
    # Cosine decay over the planned epochs (to lr_min_ratio * lr).
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(tcfg.epochs, 1), eta_min=tcfg.lr * tcfg.lr_min_ratio)
    start_epoch, best, elapsed_before = 0, float("inf"), 0.0
    last_path, best_path, log_path = out_dir / "last.pt", out_dir / "best.pt", out_dir / "log.jsonl"
    averaged_state = None
    if resume and last_path.exists():
        ckpt = torch.load(last_path, weights_only=False)
        model.load_state_dict(ckpt["state_dict"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        start_epoch, best, elapsed_before = ckpt["epoch"] + 1, ckpt["best"], ckpt["elapsed_s"]
        averaged_state = ckpt.get("ema_state_dict")
        init_record = ckpt.get("meta", {}).get("init")
    else:
        init_record = None
        if init is not None:
            # Weights only; the architecture must match (strict load). The record says where they came from.
            src = torch.load(init, weights_only=False)
            model.load_state_dict(src["state_dict"])
            init_record = {"path": str(init), "meta": src.get("meta", {})}
        if log_path.exists() and lead:
            log_path.unlink()
    # The weights validated and kept: the model's own, or their moving average (train.ema_decay),
    # starting from the loaded weights (or a resumed run's average).
    shipped = copy.deepcopy(model) if tcfg.ema_decay > 0 else model
    if averaged_state is not None and shipped is not model:
        shipped.load_state_dict(averaged_state)
    meta = {
        "dataset": dataset,
        "test_scene": test_scene or "all",
        "train_windows": len(train_w),
        "val_windows": len(val_w),
        "processes": par.world,
        "train": tcfg.__dict__,
        "init": init_record,
        "recipe": recipe,
    }
    rng = np.random.default_rng(tcfg.seed + start_epoch)
    augment = tcfg.augment_rotate or tcfg.augment_flip or tcfg.augment_scale > 1
    t0 = time.time() - elapsed_before
    budget_s = tcfg.max_minutes * 60.0
    epoch = start_epoch
    for epoch in range(start_epoch, tcfg.epochs):
        train_set.set_epoch(epoch)  # the gaps and jitter of this epoch, the same on every rank
        order = rng.permutation(len(train_set))
        n_batches = len(order) // tcfg.batch_size
        if tcfg.max_steps_per_epoch:
            n_batches = min(n_batches, tcfg.max_steps_per_epoch)
        losses, ces, guesses, obstacles, seen = [], [], [], [], 0
        t_epoch = time.perf_counter()
        bar = tqdm(range(n_batches), desc=f"epoch {epoch}", disable=not (progress and lead), leave=False)
        stop = False
        for k in bar:
            if tcfg.lr_schedule == "time":
                frac = min((time.time() - t0) / max(budget_s, 1e-9), 1.0)
                lr = tcfg.lr * (tcfg.lr_min_ratio + (1.0 - tcfg.lr_min_ratio) * 0.5 * (1.0 + np.cos(np.pi * frac)))
                # Every rank uses rank 0's rate (clocks differ by a little).
                lr = par.sum([lr if lead else 0.0])[0]
                for group in opt.param_groups:
                    group["lr"] = lr
            idx = [int(i) for i in par.shard(order[k * tcfg.batch_size : (k + 1) * tcfg.batch_size])]
            loss, parts = batch_loss(net, train_set, idx, tcfg.device, cfg.model.mode_loss_weight if cfg.model.mode_head else 0.0,
                                     par, rng if augment else None, tcfg.two_pass,
                                     cfg.model.expected_ade_weight if cfg.model.mode_head else 0.0, cfg.model.expected_ade_detach,
                                     cfg.model.guess_mode, cfg.model.guess_loss_weight,
                                     tcfg.augment_rotate, tcfg.augment_flip, tcfg.augment_scale,
                                     (cfg.model.obstacle_loss_weight, cfg.model.obstacle_loss_radius, cfg.model.obstacle_loss_substeps),
                                     cfg.model.winner)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), tcfg.grad_clip)
            opt.step()
            if shipped is not model:
                with torch.no_grad():
                    for avg, p in zip(shipped.parameters(), model.parameters()):
                        avg.lerp_(p, 1.0 - tcfg.ema_decay)
            losses.append(parts["ade"])
            ces.append(parts["ce"])
            if "guess_ade" in parts:
                guesses.append(parts["guess_ade"])
            if "obstacle" in parts:
                obstacles.append(parts["obstacle"])
            seen += tcfg.batch_size
            bar.set_postfix(loss=f"{np.mean(losses[-50:]):.3f}")
            # Every rank stops at the same step (rank 0's clock decides).
            stop = par.sum([float(lead and time.time() - t0 > budget_s)])[0] > 0
            if stop:
                break
        train_s = time.perf_counter() - t_epoch
        if tcfg.lr_schedule != "time":
            sched.step()
        val_ade, val_ade1 = evaluate_loss(shipped, val_set, 64, tcfg.device, par, tcfg.two_pass)
        elapsed = time.time() - t0
        record = {
            "epoch": epoch, "train_loss": float(np.mean(losses)) if losses else None, "train_ce": float(np.mean(ces)) if ces else None,
            "val_ade": val_ade, "val_ade1": val_ade1, "elapsed_s": elapsed, "train_samples_per_s": seen / max(train_s, 1e-9),
            "lr": opt.param_groups[0]["lr"],
        }
        if guesses:
            record["train_guess_ade"] = float(np.mean(guesses))
        if obstacles:
            record["train_obstacle"] = float(np.mean(obstacles))
        if lead:
            with log_path.open("a") as fh:
                fh.write(json.dumps(record) + "\n")
            if progress:
                print(json.dumps(record), flush=True)
            state = {"config": cfg.to_dict(), "state_dict": shipped.state_dict(),
                     "meta": {**meta, "epoch": epoch, "val_ade": val_ade, "val_ade1": val_ade1}}
            if val_ade < best:
                torch.save(state, best_path)
            averaged = {} if shipped is model else {"state_dict": model.state_dict(), "ema_state_dict": shipped.state_dict()}
            torch.save(
                {**state, **averaged, "optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "epoch": epoch,
                 "best": min(best, val_ade), "elapsed_s": elapsed},
                last_path,
            )
        best = min(best, val_ade)
        if stop or elapsed > budget_s:
            break
    summary = {"best_val_ade": best, "epochs": epoch + 1, "minutes": (time.time() - t0) / 60.0, **meta}
    if lead:
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
