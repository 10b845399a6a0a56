"""``stgnit-train``: train STGN-IT on ETH/UCY (leave-one-scene-out or all).

Example::

    stgnit-train --config config/train.yaml --test-scene hotel --out runs/hotel
    stgnit-train --test-scene all --dataset eth_ucy+sim --out runs/all --set train.max_minutes=20
    torchrun --nproc_per_node 2 -m stgnit_ros.tools.train --config config/train.yaml --test-scene hotel --out runs/hotel

Data-parallel (DDP, gloo on CPU) under ``torchrun``: every process draws the same
global batch and takes its share; the loss is normalised by the global count of
scored pedestrians, so the processes stay in step with one process on the same
global batch (``--nnodes`` for several machines works the same way).

Writes ``OUT/best.pt`` (lowest validation minADE_3), ``OUT/last.pt`` (for
``--resume``) and ``OUT/log.jsonl`` (one line per epoch: losses, time). With
``train.ema_decay`` > 0 the moving average of the weights is what is validated and
written to ``best.pt``; ``last.pt`` holds the weights and their average.

``--resume`` continues a run (weights, their average, optimiser, schedule, best validation loss, minutes).
``--init CKPT`` warm-starts a new run from another run's weights only (a fresh optimiser,
learning-rate schedule, budget and best-so-far), e.g. to fine-tune on a different data mix,
where the old run's best validation loss would not be comparable; it is recorded in the
checkpoint's ``meta["init"]``.

The library behind it: :mod:`stgnit_ros.learn.training` (:func:`~stgnit_ros.learn.training.train`)
and :mod:`stgnit_ros.learn.recipe` (:func:`~stgnit_ros.learn.recipe.load_config`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stgnit_ros.data.eth_ucy import SCENES, default_data_root
from stgnit_ros.learn.recipe import load_config
from stgnit_ros.learn.training import train


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path, help="YAML with sections model/ordering/obstacles/train (default: the dataclass defaults)")
    parser.add_argument("--dataset", choices=["eth_ucy", "sim", "eth_ucy+sim"], default="eth_ucy",
                        help="ETH/UCY, the simulated scenes, or both")
    parser.add_argument("--test-scene", choices=[*SCENES, "all"], default="all", help="ETH/UCY: left-out scene, or 'all' (every recording)")
    parser.add_argument("--sim-cache", type=Path, default=Path("runs/sim_cache"), help="cache folder of simulated scenes")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--data-root", type=Path, default=default_data_root())
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--resume", action="store_true", help="continue OUT/last.pt (weights, optimiser, schedule, budget)")
    parser.add_argument("--init", type=Path, help="warm start: weights of this checkpoint, everything else fresh")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    cfg, tcfg = load_config(args.config, args.overrides)
    if args.seed is not None:
        tcfg.seed = args.seed
    if "eth_ucy" in args.dataset and not (args.data_root / "eth_ucy").exists():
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
        init=args.init,
    )
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
