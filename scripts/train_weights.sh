#!/usr/bin/env bash
# Reproduce the shipped weights: one lane of trainings, run sequentially.
# Usage: scripts/train_weights.sh JOB [JOB ...]   with JOB one of
#   <scene>            full model, leave <scene> out (eth hotel univ zara1 zara2), or "all"
#   <scene>:wo_code    ablation without observation codes
#   <scene>:wo_clu     ablation without DBSCAN clustering
# Each job writes runs/<name>/ and copies best.pt to stgnit_ros/weights/<name>.pt.
# Two lanes in parallel (one torch thread each) use both cores of a 2-core machine.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
DATA=${DATA:-../shared/data}
for job in "$@"; do
  scene=${job%%:*}
  variant=""
  [[ "$job" == *:* ]] && variant=${job#*:}
  extra=()
  case "$variant" in
    "") name="stgnit_${scene}" ;;
    wo_code) name="stgnit_wo_code_${scene}"; extra=(--set model.use_codes=false) ;;
    wo_clu) name="stgnit_wo_clu_${scene}"; extra=(--set ordering.enabled=false) ;;
    *) echo "unknown variant $variant" >&2; exit 2 ;;
  esac
  echo "[$(date +%T)] training $name"
  "$PY" -m stgnit_ros.tools.train --config config/train.yaml --test-scene "$scene" \
    --data-root "$DATA" --out "runs/$name" --quiet "${extra[@]}"
  cp "runs/$name/best.pt" "${WEIGHTS_OUT:-stgnit_ros/weights}/$name.pt"
  cp "runs/$name/log.jsonl" "${WEIGHTS_OUT:-stgnit_ros/weights}/$name.log.jsonl"
  echo "[$(date +%T)] done $name"
done
