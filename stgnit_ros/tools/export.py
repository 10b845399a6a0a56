"""``stgnit-export``: write trained checkpoints to ONNX for the node's default backend (ONNX Runtime).

Examples::

    stgnit-export --all                                   # every shipped checkpoint (stgnit_ros/weights/*.pt)
    stgnit-export runs/my_model.pt --out-dir exported/    # one checkpoint

Each checkpoint ``<stem>.pt`` gets ``<stem>.nodes.onnx``, ``<stem>.edges.onnx``, ``<stem>.decode.onnx`` and
``<stem>.onnx.json`` beside it (or in ``--out-dir``), checked against torch on an example two-pass
prediction. Rerun ``stgnit-export --all`` whenever the shipped weights change: the node refuses ONNX
files exported from other weights. The library behind it: :mod:`stgnit_ros.learn.export`;
the files' tensors: ``docs/onnx.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stgnit_ros.learn.export import export_checkpoint, shipped_checkpoints


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoints", nargs="*", type=Path, help="checkpoints (.pt) to export")
    parser.add_argument("--all", action="store_true", help="every shipped checkpoint (stgnit_ros/weights/*.pt)")
    parser.add_argument("--out-dir", type=Path, default=None, help="folder for the files (default: beside each checkpoint)")
    parser.add_argument("--no-verify", action="store_true", help="skip the comparison with torch")
    args = parser.parse_args(argv)
    paths = list(args.checkpoints) + (shipped_checkpoints() if args.all else [])
    if not paths:
        parser.error("name checkpoints, or --all")
    for path in paths:
        if not path.is_file():
            parser.error(f"no checkpoint {path}")
        result = export_checkpoint(path, args.out_dir, verify=not args.no_verify)
        print(f"{path.name}: {', '.join(p.name for p in result.files.values())} (largest difference to torch {result.max_abs_diff:.2g})",
              flush=True)


if __name__ == "__main__":
    main()
