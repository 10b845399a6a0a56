"""``stgnit-train``: train STGN-IT on ETH/UCY (leave-one-scene-out or all).

Example::

    stgnit-train --config config/train/default.yaml --out runs/stgnit_all            # the default model
    stgnit-train --config config/train/loso.yaml --test-scene hotel --out runs/stgnit_hotel
    stgnit-train --config config/train/ablations.yaml --variant wo_code --test-scene hotel --out runs/stgnit_wo_code_hotel
    stgnit-train --test-scene all --dataset eth_ucy+sim --out runs/all --set train.max_minutes=20   # one stage, defaults
    torchrun --nproc_per_node 2 -m stgnit_ros.tools.train --config config/train/loso.yaml --test-scene hotel --out runs/hotel

A family file (``config/train/<family>.yaml``) holds the recipe of the shipped models of one family: every setting
and the stages, each warm-started from the one before (``OUT/stage<k>/``, the last in ``OUT``). A config without
stages trains one stage on ``--dataset``. ``--set`` overrides apply to every stage; the resolved recipe is stored
in every checkpoint (``meta["recipe"]``).

Data-parallel (DDP, gloo on CPU) under ``torchrun``: every process draws the same
global batch and takes its share; the loss is normalised by the global count of
scored pedestrians, so the processes stay in step with one process on the same
global batch (``--nnodes`` for several machines works the same way).

Each stage writes ``best.pt`` (lowest validation minADE_3), ``last.pt`` (for
``--resume``) and ``log.jsonl`` (one line per epoch: losses, time) in its folder. With
``train.ema_decay`` > 0 the moving average of the weights is what is validated and
written to ``best.pt``; ``last.pt`` holds the weights and their average.

``--resume`` continues a run (weights, their average, optimiser, schedule, best validation loss, minutes).
``--init CKPT`` warm-starts a new run from another run's weights only (a fresh optimiser,
learning-rate schedule, budget and best-so-far), e.g. to fine-tune on a different data mix,
where the old run's best validation loss would not be comparable; it is recorded in the
checkpoint's ``meta["init"]``.

The library behind it: :mod:`stgnit_ros.learn.recipe` (:func:`~stgnit_ros.learn.recipe.resolve_recipe`,
:func:`~stgnit_ros.learn.recipe.run_recipe`) and :mod:`stgnit_ros.learn.training` (:func:`~stgnit_ros.learn.training.train`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stgnit_ros.data.eth_ucy import SCENES, default_data_root
from stgnit_ros.learn.recipe import read_config_file, resolve_recipe, run_recipe, single_stage_recipe


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path, help="family file config/train/<family>.yaml, or a YAML with sections "
                        "model/ordering/obstacles/train (default: the dataclass defaults)")
    parser.add_argument("--dataset", choices=["eth_ucy", "sim", "eth_ucy+sim"], default=None,
                        help="without stages: ETH/UCY (default), the simulated scenes, or both")
    parser.add_argument("--test-scene", choices=[*SCENES, "all"], default=None,
                        help="ETH/UCY: left-out scene, or 'all' (every recording); a family file: one of its scenes")
    parser.add_argument("--variant", help="a family file's variant (ablations: wo_code, wo_clu)")
    parser.add_argument("--sim-cache", type=Path, default=Path("runs/sim_cache"), help="cache folder of simulated scenes")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--data-root", type=Path, default=default_data_root())
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE")
    parser.add_argument("--seed", type=int, help="as --set train.seed=N")
    parser.add_argument("--resume", action="store_true", help="continue: stages done are kept, the next one continues its "
                        "last.pt (weights, optimiser, schedule, budget)")
    parser.add_argument("--init", type=Path, help="warm start: weights of this checkpoint, everything else fresh")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    overrides = [*args.overrides, *([f"train.seed={args.seed}"] if args.seed is not None else [])]
    data = read_config_file(args.config) if args.config is not None else {}
    try:
        if data.get("stages"):
            if args.dataset is not None:
                parser.error(f"{args.config} names each stage's dataset: leave out --dataset")
            recipe = resolve_recipe(data, args.test_scene, args.variant, overrides)
        else:
            if args.variant is not None:
                parser.error("--variant needs a family file with variants (config/train/ablations.yaml)")
            recipe = single_stage_recipe(args.config, overrides, args.dataset or "eth_ucy", args.test_scene or "all")
    except ValueError as exc:
        parser.error(str(exc))
    if any("eth_ucy" in st["dataset"] for st in recipe["stages"]) and not (args.data_root / "eth_ucy").exists():
        parser.error(f"no ETH/UCY data under {args.data_root} (expected {args.data_root}/eth_ucy)")
    summary = run_recipe(recipe, args.out, args.data_root, resume=args.resume, progress=not args.quiet,
                         cache_dir=args.sim_cache, init=args.init)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
