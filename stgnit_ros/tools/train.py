"""``stgnit-train``: train STGN-IT on ETH/UCY (leave-one-scene-out or all).

Example::

    stgnit-train --config config/train.yaml --test-scene hotel --out runs/hotel
    stgnit-train --test-scene all --out runs/all --set train.max_minutes=20

Writes ``OUT/best.pt`` (lowest validation minADE_3), ``OUT/last.pt`` (for
``--resume``) and ``OUT/log.jsonl`` (one line per epoch: losses, time).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from tqdm import tqdm

from stgnit_ros.config import StgnitConfig, TrainConfig, build_dataclass
from stgnit_ros.core.graph import collate
from stgnit_ros.core.model import STGNIT, best_of_k_ade_loss
from stgnit_ros.data.eth_ucy import SCENES, default_data_root, load_split, windows
from stgnit_ros.data.samples import TrainingSamples


def _parse_value(text: str) -> Any:
    return yaml.safe_load(text)


def load_config(path: Path | None, overrides: list[str]) -> tuple[StgnitConfig, TrainConfig]:
    """Read a YAML config (sections model/ordering/obstacles/train) plus ``a.b=v`` overrides."""
    data: dict[str, dict[str, Any]] = {}
    if path is not None:
        data = yaml.safe_load(Path(path).read_text()) or {}
    for item in overrides:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ValueError(f"override must look like section.key=value, got {item!r}")
        key, value = item.split("=", 1)
        section, name = key.split(".", 1)
        data.setdefault(section, {})[name] = _parse_value(value)
    unknown = set(data) - {"model", "ordering", "obstacles", "train"}
    if unknown:
        raise ValueError(f"unknown config sections: {sorted(unknown)}")
    cfg = StgnitConfig.from_dict(data)
    train = build_dataclass(TrainConfig, data.get("train", {}))
    return cfg, train


def _windows(recs: list, mode: str) -> list:
    out = []
    for rec in recs:
        out.extend(windows(rec, mode))
    return out


def training_recordings(dataset: str, data_root: Path, test_scene: str | None, part: str, cache_dir: Path | None = None) -> list:
    """Training (``part='train'``) or validation (``'val'``) recordings of a dataset.

    ``eth_ucy``: leave-one-scene-out splits (``test_scene`` None = every recording).
    ``sim``: the simulated scenes (``data/simulated.py``; their own seeds per split).
    """
    if dataset == "sim":
        from stgnit_ros.data.simulated import load_simulated

        return load_simulated(part, cache_dir=cache_dir)
    return load_split(data_root, test_scene, part)


def evaluate_loss(model: STGNIT, samples: TrainingSamples, batch_size: int, device: str) -> float:
    """Pedestrian-weighted minADE_K over ``samples`` (no augmentation)."""
    model.eval()
    total, count = 0.0, 0
    with torch.no_grad():
        for lo in range(0, len(samples), batch_size):
            batch = collate([samples[i] for i in range(lo, min(lo + batch_size, len(samples)))]).to(device)
            n = int(batch.future_mask.sum())
            if n:
                total += float(best_of_k_ade_loss(model(batch), batch)) * n
                count += n
    model.train()
    return total / max(count, 1)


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
) -> dict[str, Any]:
    """Train one model; returns a summary (best validation loss, epochs, minutes)."""
    torch.manual_seed(tcfg.seed)
    np.random.seed(tcfg.seed)
    torch.set_num_threads(tcfg.threads)
    out_dir.mkdir(parents=True, exist_ok=True)
    train_w = _windows(training_recordings(dataset, data_root, test_scene, "train", cache_dir), tcfg.mode)
    val_w = _windows(training_recordings(dataset, data_root, test_scene, "val", cache_dir), tcfg.mode)
    train_set = TrainingSamples(
        train_w,
        cfg.ordering,
        cfg.obstacles,
        rotate=tcfg.augment_rotate,
        flip=tcfg.augment_flip,
        gap_prob=tcfg.augment_gap_prob,
        seed=tcfg.seed,
    )
    val_set = TrainingSamples(val_w, cfg.ordering, cfg.obstacles)
    val_cache = [val_set[i] for i in range(len(val_set))]
    model = STGNIT(cfg.model).to(tcfg.device)
    opt = torch.optim.Adam(model.parameters(), lr=tcfg.lr)
    # Cosine decay over the planned epochs (to lr_min_ratio * lr): a short CPU
    # budget converges better than with the constant rate of a 200-epoch run.
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(tcfg.epochs, 1), eta_min=tcfg.lr * tcfg.lr_min_ratio)
    start_epoch, best, elapsed_before = 0, float("inf"), 0.0
    last_path, best_path, log_path = out_dir / "last.pt", out_dir / "best.pt", out_dir / "log.jsonl"
    if resume and last_path.exists():
        ckpt = torch.load(last_path, weights_only=False)
        model.load_state_dict(ckpt["state_dict"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        start_epoch, best, elapsed_before = ckpt["epoch"] + 1, ckpt["best"], ckpt["elapsed_s"]
    elif log_path.exists():
        log_path.unlink()
    meta = {
        "dataset": dataset,
        "test_scene": test_scene or "all",
        "train_windows": len(train_w),
        "val_windows": len(val_w),
        "train": tcfg.__dict__,
    }
    rng = np.random.default_rng(tcfg.seed + start_epoch)
    t0 = time.time() - elapsed_before
    budget_s = tcfg.max_minutes * 60.0
    epoch = start_epoch
    for epoch in range(start_epoch, tcfg.epochs):
        order = rng.permutation(len(train_set))
        n_batches = len(order) // tcfg.batch_size
        if tcfg.max_steps_per_epoch:
            n_batches = min(n_batches, tcfg.max_steps_per_epoch)
        losses = []
        bar = tqdm(range(n_batches), desc=f"epoch {epoch}", disable=not progress, leave=False)
        for k in bar:
            idx = order[k * tcfg.batch_size : (k + 1) * tcfg.batch_size]
            batch = collate([train_set[int(i)] for i in idx]).to(tcfg.device)
            loss = best_of_k_ade_loss(model(batch), batch)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), tcfg.grad_clip)
            opt.step()
            losses.append(float(loss.detach()))
            bar.set_postfix(loss=f"{np.mean(losses[-50:]):.3f}")
            if time.time() - t0 > budget_s:
                break
        sched.step()
        val = evaluate_loss(model, _ListSamples(val_cache), 64, tcfg.device)
        elapsed = time.time() - t0
        record = {"epoch": epoch, "train_loss": float(np.mean(losses)) if losses else None, "val_ade": val, "elapsed_s": elapsed}
        with log_path.open("a") as fh:
            fh.write(json.dumps(record) + "\n")
        if progress:
            print(json.dumps(record), flush=True)
        state = {"config": cfg.to_dict(), "state_dict": model.state_dict(), "meta": {**meta, "epoch": epoch, "val_ade": val}}
        if val < best:
            best = val
            torch.save(state, best_path)
        torch.save(
            {**state, "optimizer": opt.state_dict(), "scheduler": sched.state_dict(), "epoch": epoch, "best": best, "elapsed_s": elapsed},
            last_path,
        )
        if elapsed > budget_s:
            break
    summary = {"best_val_ade": best, "epochs": epoch + 1, "minutes": (time.time() - t0) / 60.0, **meta}
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


class _ListSamples:
    """Pre-built validation scenes, indexable like :class:`TrainingSamples`."""

    def __init__(self, scenes: list) -> None:
        self.scenes = scenes

    def __len__(self) -> int:
        return len(self.scenes)

    def __getitem__(self, i: int):
        return self.scenes[i]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path, help="YAML with sections model/ordering/obstacles/train (default: the dataclass defaults)")
    parser.add_argument("--dataset", choices=["eth_ucy", "sim"], default="eth_ucy", help="ETH/UCY or the simulated scenes")
    parser.add_argument("--test-scene", choices=[*SCENES, "all"], default="all", help="ETH/UCY: left-out scene, or 'all' (every recording)")
    parser.add_argument("--sim-cache", type=Path, default=Path("runs/sim_cache"), help="cache folder of simulated scenes")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--data-root", type=Path, default=default_data_root())
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    cfg, tcfg = load_config(args.config, args.overrides)
    if args.seed is not None:
        tcfg.seed = args.seed
    if args.dataset == "eth_ucy" and not (args.data_root / "eth_ucy").exists():
        parser.error(f"no ETH/UCY data under {args.data_root} (expected {args.data_root}/eth_ucy)")
    scene = None if args.test_scene == "all" or args.dataset == "sim" else args.test_scene
    summary = train(
        cfg,
        tcfg,
        scene,
        args.out,
        args.data_root,
        resume=args.resume,
        progress=not args.quiet,
        dataset=args.dataset,
        cache_dir=args.sim_cache,
    )
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
