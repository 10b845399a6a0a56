"""``stgnit-eval``: the paper's Table 1 and ablations on ETH/UCY, per the protocol.

Example::

    stgnit-eval --data-root ../shared/data --out out/eval

Writes ``OUT/results.md``, ``OUT/results.json`` and one PNG per scene
(``OUT/<scene>.png``), and prints the Markdown. Uses the shipped weights
(``stgnit_ros/weights``) unless ``--weights DIR`` is given. The library behind it:
:mod:`stgnit_ros.learn.evaluation` (:func:`~stgnit_ros.learn.evaluation.run_evaluation`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from stgnit_ros.data.eth_ucy import SCENES, default_data_root
from stgnit_ros.learn.evaluation import SIM_SCENE, run_evaluation
from stgnit_ros.weights import weights_dir


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data-root", type=Path, default=default_data_root())
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--weights", type=Path, default=None, help="folder of <model>_<scene>.pt (default: shipped weights)")
    parser.add_argument("--scenes", nargs="+", choices=list(SCENES), default=list(SCENES))
    parser.add_argument(
        "--dataset", choices=["eth_ucy", "sim"], default="eth_ucy",
        help="sim: the simulated test scenes (stgnit_sim.pt if present, else stgnit_all.pt)",
    )
    parser.add_argument("--sim-cache", type=Path, default=Path("runs/sim_cache"), help="cache folder of simulated scenes")
    parser.add_argument("--max-windows", type=int, default=None, help="evaluate only the first N windows per scene and condition")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--backend", choices=["torch", "onnxruntime"], default="torch",
                        help="the network's runtime (onnxruntime: the exported graphs beside each checkpoint)")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    scenes = [SIM_SCENE] if args.dataset == "sim" else args.scenes
    if args.dataset == "eth_ucy" and not (args.data_root / "eth_ucy").exists():
        parser.error(f"no ETH/UCY data under {args.data_root} (expected {args.data_root}/eth_ucy)")
    torch.set_num_threads(args.threads)
    weights = args.weights or weights_dir()
    _, md = run_evaluation(scenes, args.data_root, weights, args.out, args.max_windows, not args.quiet, args.sim_cache,
                           log=lambda text: print(text, flush=True), backend=args.backend)
    print(md)


if __name__ == "__main__":
    main()
