"""Average the weights of checkpoints of one architecture (a uniform "soup"): one checkpoint out.

Usage: .venv/bin/python scripts/average_weights.py OUT.pt IN.pt [IN.pt ...]

Meant for runs warm-started from the same weights (e.g. three recipes trained from one scene's
checkpoint: ``docs/results/diag/README.md``, "The average of ..."), which stay close enough
in weight space for their mean to be a model of its own. Floating-point tensors are averaged (in
float64, stored in their own dtype); other tensors are taken from the first checkpoint, as are its
``config`` and ``meta``; ``meta["averaged"]`` lists the inputs. The inputs must have the same model
config (as the predictor reads it: keys a checkpoint written before an option existed get that
option's default) and the same tensor names and shapes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from stgnit_ros.config import ModelConfig, StgnitConfig  # noqa: E402


def _model_config(ckpt: dict) -> ModelConfig:
    """The ``ModelConfig`` of a checkpoint as :meth:`TwoPassPredictor.load` reads it (defaults filled in)."""
    return StgnitConfig.from_dict(ckpt["config"], checkpoint=True).model


def average_checkpoints(paths: list[Path]) -> dict:
    """The checkpoint dict (``config``, ``state_dict``, ``meta``) whose weights are the mean of ``paths``'."""
    if not paths:
        raise ValueError("no checkpoints to average")
    cks = [torch.load(p, map_location="cpu", weights_only=False) for p in paths]
    first = cks[0]
    first_model = _model_config(first)
    for path, ck in zip(paths[1:], cks[1:]):
        if _model_config(ck) != first_model:
            raise ValueError(f"{path}: another model config than {paths[0]}")
        if {k: v.shape for k, v in ck["state_dict"].items()} != {k: v.shape for k, v in first["state_dict"].items()}:
            raise ValueError(f"{path}: other tensors than {paths[0]}")
    state = {}
    for key, value in first["state_dict"].items():
        if value.is_floating_point():
            state[key] = (sum(ck["state_dict"][key].double() for ck in cks) / len(cks)).to(value.dtype)
        else:
            state[key] = value
    meta = dict(first.get("meta", {}), averaged=[str(p) for p in paths])
    return dict(first, state_dict=state, meta=meta)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) < 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    out, inputs = Path(args[0]), [Path(a) for a in args[1:]]
    torch.save(average_checkpoints(inputs), out)
    print(f"{out}: mean of {len(inputs)} checkpoints")
    return 0


if __name__ == "__main__":
    sys.exit(main())
