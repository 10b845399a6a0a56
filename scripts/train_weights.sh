#!/usr/bin/env bash
# Reproduce the shipped weights from their recipes (config/train/*.yaml): one lane of trainings, run sequentially.
# Usage: scripts/train_weights.sh JOB [JOB ...]   with JOB one of
#   all                the default model (config/train/default.yaml)
#   <scene>            a leave-one-scene-out model (config/train/loso.yaml; eth hotel univ zara1 zara2)
#   <scene>:<variant>  an ablation (config/train/ablations.yaml; hotel or univ, wo_code or wo_clu)
# Each job runs its recipe's stages (stgnit-train; runs/<name>/stage<k>, the last in runs/<name>) and copies
# best.pt and log.jsonl to stgnit_ros/weights/ (WEIGHTS_OUT). The budgets are wall-clock minutes: on another
# machine the same recipe does a different number of epochs.
# Two lanes in parallel (one torch thread each) use both cores of a 2-core machine; a stage with processes: 2
# runs as one process unless the job is started under torchrun (the same global batch either way).
# RESUME=1 continues each job (stages done are kept). SETS="section.key=value ..." adds --set overrides to every
# stage of every job (recorded in the checkpoints' recipe).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
DATA=${DATA:-../shared/data}
for job in "$@"; do
  scene=${job%%:*}
  variant=""
  [[ "$job" == *:* ]] && variant=${job#*:}
  extra=()
  if [[ "$scene" == all ]]; then
    name=stgnit_all; extra=(--config config/train/default.yaml)
  elif [[ -z "$variant" ]]; then
    name="stgnit_${scene}"; extra=(--config config/train/loso.yaml --test-scene "$scene")
  else
    name="stgnit_${variant}_${scene}"; extra=(--config config/train/ablations.yaml --test-scene "$scene" --variant "$variant")
  fi
  [[ "${RESUME:-0}" == 1 ]] && extra+=(--resume)
  for kv in ${SETS:-}; do extra+=(--set "$kv"); done
  echo "[$(date +%T)] training $name"
  OMP_NUM_THREADS=1 "$PY" -m stgnit_ros.tools.train "${extra[@]}" --data-root "$DATA" --out "runs/$name" --quiet
  cp "runs/$name/best.pt" "${WEIGHTS_OUT:-stgnit_ros/weights}/$name.pt"
  cp "runs/$name/log.jsonl" "${WEIGHTS_OUT:-stgnit_ros/weights}/$name.log.jsonl"
  echo "[$(date +%T)] done $name"
done
