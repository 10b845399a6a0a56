#!/usr/bin/env bash
# The v3 candidate default model (docs/results/diag/v3_screen.md): the default model's last-stage settings
# (config/train.yaml) with the agent frame, from scratch on ETH/UCY + the simulated scenes, one stage,
# 60 wall-clock minutes (cosine rate over them), 250 steps per epoch so that runs/v3_default/last.pt is
# rewritten every few minutes. One thread, nice 15. RESUME=1 continues runs/v3_default/last.pt (or
# checkpoints/v3_default.last.pt when there is none); MINUTES=N sets the total budget (minutes already trained count).
set -euo pipefail
cd "$(dirname "$0")/.."
out=runs/v3_default
extra=()
if [[ "${RESUME:-0}" == 1 ]]; then
  mkdir -p "$out"
  [[ -f "$out/last.pt" ]] || cp checkpoints/v3_default.last.pt "$out/last.pt"
  [[ -f "$out/log.jsonl" ]] || cp checkpoints/v3_default.log.jsonl "$out/log.jsonl"
  extra+=(--resume)
fi
OMP_NUM_THREADS=1 nice -n 15 .venv/bin/python -m stgnit_ros.tools.train --config config/train.yaml --dataset eth_ucy+sim \
  --test-scene all --out "$out" --quiet "${extra[@]}" \
  --set model.agent_frame=true --set train.max_minutes="${MINUTES:-60}" --set train.max_steps_per_epoch=250 \
  --set train.threads=1 --set train.seed=0
