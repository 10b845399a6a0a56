#!/usr/bin/env bash
# Regenerate every figure of the README's results with the shipped weights:
#   ETH/UCY Table 1 + ablations + obstacle shares, the simulated test scenes,
#   and the bundled bags replayed through the node.
# Usage: scripts/reproduce_results.sh [OUT]   (default out/results; needs ../shared/data)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/results}
BIN=.venv/bin
mkdir -p "$OUT"
"$BIN/stgnit-eval" --data-root ../shared/data --out "$OUT/eth_ucy" --quiet
# Simulated test scenes (data/simulated.py): the shipped simulated-scene model stgnit_sim.pt,
# then the default model (trained on ETH/UCY only) zero-shot.
"$BIN/stgnit-eval" --dataset sim --out "$OUT/sim" --quiet
mkdir -p "$OUT/sim_weights"
cp stgnit_ros/weights/stgnit_all.pt "$OUT/sim_weights/stgnit_sim.pt"
"$BIN/stgnit-eval" --dataset sim --weights "$OUT/sim_weights" --out "$OUT/sim_zero_shot" --quiet
for bag in bags/sim_*/; do
  name=$(basename "$bag")
  rm -rf "$OUT/replay/$name"
  mkdir -p "$OUT/replay"
  "$BIN/stgnit-replay" "$bag" --json "$OUT/replay/$name.json" --png "$OUT/replay/$name.png" --out "$OUT/replay/$name"
done
