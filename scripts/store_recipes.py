"""Write each shipped checkpoint's training recipe into its metadata (``meta["recipe"]``) and the recipe's run-time
settings into its config (the trained settings kept in ``meta["trained_config"]``), weights untouched.

Usage::

    .venv/bin/python scripts/store_recipes.py            # every stgnit_ros/weights/*.pt
    .venv/bin/python scripts/store_recipes.py --check    # only check, change nothing

For each checkpoint the recipe is found among ``config/train/*.yaml`` by the checkpoint's name and checked against
what the checkpoint records (its settings and the chain of warm-started runs in ``meta``); a mismatch stops the
script before anything is written. The weights are compared tensor by tensor (values, dtype, shape) before and
after; ``test/data/shipped_weights_sha256.json`` keeps their digests (written from the checkpoints as they are
when it does not exist yet). The exported network's ``<stem>.onnx.json`` and ``test/data/weights_figures.json`` name
the checkpoint file's SHA-256: where they named the old file it is replaced by the new one (the graphs and the
figures are those of the same weights).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stgnit_ros.config import StgnitConfig  # noqa: E402
from stgnit_ros.learn.recipe import (  # noqa: E402
    find_recipe,
    history_mismatches,
    set_shipped_config,
    shipped_config,
    stage_settings,
)
from stgnit_ros.weights import weights_dir  # noqa: E402

DIGESTS = REPO / "test" / "data" / "shipped_weights_sha256.json"
#: The stored evaluation figures of the shipped checkpoints (scripts/weights_fixture.py), which name each file's SHA-256.
FIGURES = REPO / "test" / "data" / "weights_figures.json"


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def weights_sha256(state_dict: dict[str, torch.Tensor]) -> str:
    """SHA-256 over every tensor's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(state_dict):
        t = state_dict[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes() if t.dtype != torch.bfloat16 else t.view(torch.int16).numpy().tobytes())
    return h.hexdigest()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="check only")
    args = parser.parse_args()
    paths = sorted(weights_dir().glob("*.pt"))
    digests = json.loads(DIGESTS.read_text()) if DIGESTS.exists() else {}
    plans = []
    for path in paths:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        recipe = find_recipe(path.stem)
        problems = history_mismatches(recipe, ckpt["meta"])
        trained = ckpt["meta"].get("trained_config", ckpt["config"])
        if StgnitConfig.from_dict(trained, checkpoint=True) != stage_settings(recipe, 0)[0]:
            problems.append("the checkpoint's trained settings differ from the recipe's model/ordering/obstacles")
        digest = weights_sha256(ckpt["state_dict"])
        if path.name in digests and digests[path.name] != digest:
            problems.append(f"weights differ from {DIGESTS.name}")
        if problems:
            print(f"{path.name}: {'; '.join(problems)}", file=sys.stderr)
            return 1
        digests.setdefault(path.name, digest)
        plans.append((path, ckpt, recipe))
        print(f"{path.name}: recipe {recipe['family']} ({recipe['name']}) matches its {len(recipe['stages'])} runs")
    if args.check:
        return 0
    if not DIGESTS.exists():
        DIGESTS.parent.mkdir(parents=True, exist_ok=True)
        DIGESTS.write_text(json.dumps(digests, indent=1, sort_keys=True) + "\n")
    grown = 0
    for path, ckpt, recipe in plans:
        stored = {**recipe, "stage": len(recipe["stages"])}
        shipped = shipped_config(recipe).to_dict()
        if ckpt["meta"].get("recipe") == stored and StgnitConfig.from_dict(ckpt["config"], checkpoint=True).to_dict() == shipped:
            continue
        old_sha, old_size = file_sha256(path), path.stat().st_size
        ckpt["meta"]["recipe"] = stored
        set_shipped_config(ckpt, recipe)  # the run-time settings written in, the trained ones kept
        torch.save(ckpt, path)
        again = torch.load(path, map_location="cpu", weights_only=False)
        if weights_sha256(again["state_dict"]) != digests[path.name] or again["meta"]["recipe"] != stored:
            print(f"{path.name}: weights or recipe changed on writing", file=sys.stderr)
            return 1
        grown += path.stat().st_size - old_size
        for named in (path.with_name(f"{path.stem}.onnx.json"), FIGURES):  # files that name the checkpoint's bytes
            text = named.read_text() if named.exists() else ""
            if text.count(old_sha) == 1:
                named.write_text(text.replace(old_sha, file_sha256(path)))  # that one value, the file as it was
        print(f"{path.name}: recipe stored ({path.stat().st_size - old_size:+d} bytes)")
    print(f"checkpoints grew by {grown} bytes in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
