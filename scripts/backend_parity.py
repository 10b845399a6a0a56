"""The ONNX Runtime backend against torch on the shipped weights: docs/results/onnx/ (docs/speed.md, "Accuracy unchanged").

Runs ``stgnit-eval --max-windows 40`` with each backend (``eval_subset40_<backend>.json``) and replays every bundled
bag ``bags/sim_*`` with each (``replays_by_backend.json``), then prints the largest difference of any figure. Usage::

    .venv/bin/python scripts/backend_parity.py [--out docs/results/onnx]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BACKENDS = ("torch", "onnxruntime")


def numbers(value: object, path: str = "") -> dict[str, float]:
    """Every number of a JSON value by its path."""
    if isinstance(value, dict):
        return {k: v for key, item in value.items() for k, v in numbers(item, f"{path}/{key}").items()}
    if isinstance(value, list):
        return {k: v for i, item in enumerate(value) for k, v in numbers(item, f"{path}/{i}").items()}
    return {path: float(value)} if isinstance(value, (int, float)) and not isinstance(value, bool) else {}


def largest_difference(a: object, b: object) -> tuple[float, int]:
    """The largest absolute difference of the numbers two JSON values share, and how many they share."""
    na, nb = numbers(a), numbers(b)
    shared = set(na) & set(nb)
    return max((abs(na[k] - nb[k]) for k in shared), default=0.0), len(shared)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "results" / "onnx")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    bin_dir = Path(sys.executable).parent
    evals = {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend in BACKENDS:
            out = Path(tmp) / backend
            subprocess.run([str(bin_dir / "stgnit-eval"), "--max-windows", "40", "--backend", backend, "--quiet",
                            "--out", str(out)], check=True, cwd=REPO, stdout=subprocess.DEVNULL)
            evals[backend] = json.loads((out / "results.json").read_text())
            (args.out / f"eval_subset40_{backend}.json").write_text(json.dumps(evals[backend], indent=1) + "\n")
        replays: dict[str, dict] = {}
        for bag in sorted((REPO / "bags").glob("sim_*/")):
            for backend in BACKENDS:
                js = Path(tmp) / f"{bag.name}_{backend}.json"
                subprocess.run([str(bin_dir / "stgnit-replay"), str(bag), "--backend", backend, "--json", str(js)], check=True,
                               cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                replays.setdefault(bag.name, {})[backend] = json.loads(js.read_text())
    (args.out / "replays_by_backend.json").write_text(json.dumps(replays, indent=1) + "\n")
    diff, n = largest_difference(evals["torch"], evals["onnxruntime"])
    print(f"stgnit-eval, first 40 windows: {n} figures, largest difference {diff:.2g}")
    for name, by in replays.items():
        diff, n = largest_difference(by["torch"], by["onnxruntime"])
        print(f"replay {name}: {n} figures, largest difference {diff:.2g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
