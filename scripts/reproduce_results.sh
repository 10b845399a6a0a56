#!/usr/bin/env bash
# Regenerate every figure of the README's results with the shipped weights:
#   ETH/UCY Table 1 + ablations + obstacle shares, the simulated test scenes,
#   and the bundled bags replayed through the node.
# Usage: scripts/reproduce_results.sh [OUT]   (default out/results; needs ../shared/data)
#   SPEED=0 skips the benchmarks, EDGE_RADIUS=0 the edge-radius sweep (the slow parts).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/results}
BIN=.venv/bin
mkdir -p "$OUT"
"$BIN/stgnit-eval" --data-root ../shared/data --out "$OUT/eth_ucy" --quiet
# Simulated test scenes (data/sim_dataset.py, held out of every training): the default model
# stgnit_all.pt (trained on every ETH/UCY recording and the simulated training scenes).
"$BIN/stgnit-eval" --dataset sim --out "$OUT/sim" --quiet
# Walkers heading at a wall / a column in a map given to the predictor.
"$BIN/stgnit-scenarios" --out "$OUT/scenarios.json" | tee "$OUT/scenarios.md"
for bag in bags/sim_*/; do
  name=$(basename "$bag")
  rm -rf "$OUT/replay/$name"
  mkdir -p "$OUT/replay"
  "$BIN/stgnit-replay" "$bag" --json "$OUT/replay/$name.json" --png "$OUT/replay/$name.png" --out "$OUT/replay/$name"
done
[[ "${SPEED:-1}" == 1 ]] || exit 0
# Speed (docs/speed.md): the node's tick at the defaults, then fully connected (the paper's graph).
mkdir -p "$OUT/bench" "$OUT/edge_radius"
"$BIN/stgnit-bench" --out "$OUT/bench/bench-results.json" --details "$OUT/bench/bench-details.json" | tee "$OUT/bench/bench.txt"
"$BIN/stgnit-bench" --edge-radius 0 --min-tracks 0 --threads 1 --ticks 100 --models stgnit,stgnit_first_pass \
  --out "$OUT/bench/fully-connected-results.json" --details "$OUT/bench/fully-connected-details.json" | tee "$OUT/bench/fully-connected.txt"
[[ "${EDGE_RADIUS:-1}" == 1 ]] || exit 0
# Edge radii on every evaluation window: in every window, then from 24 tracks on (the node's default rule).
for scene in eth hotel univ zara1 zara2; do
  "$BIN/stgnit-bench" radius --scene "$scene" --data-root ../shared/data --max-windows 100000 --conditions f,p,p-c \
    --radii 0,10,10/3,10/2,6/3,6/2,4/2 --latency-n "" --out "$OUT/edge_radius/all_windows_$scene.json"
  "$BIN/stgnit-bench" radius --scene "$scene" --data-root ../shared/data --max-windows 100000 --conditions f,p,p-c \
    --radii 0,6/3,4/2 --min-tracks 24 --latency-n "" --out "$OUT/edge_radius/final_$scene.json"
done
"$BIN/stgnit-bench" radius --scene eth --data-root ../shared/data --max-windows 100000 --conditions f,p,p-c \
  --radii 0,10/6,10/5,8/8,8/5,6/6,6/4 --latency-n "" --out "$OUT/edge_radius/all_windows_eth_more.json"
