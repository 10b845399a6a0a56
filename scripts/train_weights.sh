#!/usr/bin/env bash
# Reproduce the shipped weights: one lane of trainings, run sequentially.
# Usage: scripts/train_weights.sh JOB [JOB ...]   with JOB = NAME[:VARIANT][@MINUTES], NAME one of
#   <scene>            full model, leave <scene> out (eth hotel univ zara1 zara2)
#   all                the default model: every ETH/UCY recording
#   sim                the simulated scenes only
# Every ETH/UCY job also trains on the simulated training scenes (walls, columns, doorways,
# kiosks in the way: obstacle nodes to learn from); DATASET=eth_ucy leaves them out (as one
# warm-started run of the shipped weights did: INIT=1 DATASET=eth_ucy, CHANGELOG.md).
# VARIANT: wo_code (no observation state anywhere), wo_clu (nodes in shuffled order).
# MINUTES: the job's wall-clock budget (the learning rate's cosine decay spans it); default 30.
# Or @<N>e (e.g. hotel@9e): N epochs, the cosine decay spanning them, however long they take
# (to repeat an earlier run's epochs on a machine of another speed).
# Each job writes runs/<name>/ and copies best.pt and log.jsonl to stgnit_ros/weights/ (WEIGHTS_OUT)
# and last.pt to checkpoints/ (CKPT_OUT).
# Two lanes in parallel (one torch thread each) use both cores of a 2-core machine; or one
# job on both cores: torchrun --nproc_per_node 2 -m stgnit_ros.tools.train ... (DDP, gloo).
# RESUME=1 continues each job from runs/<name>/last.pt, or from the committed
# checkpoints/<name>.last.pt when runs/ has none (a new session); MINUTES is then the
# job's total budget including the minutes already trained (see each log's elapsed_s).
# INIT=1 warm-starts each job from the shipped stgnit_ros/weights/<name>.pt (weights only: a
# fresh optimiser, schedule, budget and best-so-far; stgnit-train --init), e.g. to fine-tune
# the shipped models on another data mix; MINUTES is then the job's new minutes.
# INIT_FROM=DIR warm-starts from DIR/<name>.pt instead (e.g. earlier shipped weights:
# git show <commit>:stgnit_ros/weights/<name>.pt > DIR/<name>.pt).
# SETS="section.key=value ..." adds --set overrides to every job (e.g. train.augment_gap_prob=0.1).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
DATA=${DATA:-../shared/data}
for job in "$@"; do
  minutes=30
  budget=()
  [[ "$job" == *@* ]] && minutes=${job#*@} && job=${job%@*}
  if [[ "$minutes" == *e ]]; then
    budget=(--set train.lr_schedule=epochs --set train.epochs="${minutes%e}")
    minutes=600
  fi
  scene=${job%%:*}
  variant=""
  [[ "$job" == *:* ]] && variant=${job#*:}
  extra=()
  dataset=${DATASET:-eth_ucy+sim}
  test_scene=$scene
  [[ "$scene" == sim ]] && dataset=sim && test_scene=all
  case "$variant" in
    "") name="stgnit_${scene}" ;;
    wo_code) name="stgnit_wo_code_${scene}"; extra=(--set model.use_codes=false) ;;
    wo_clu) name="stgnit_wo_clu_${scene}"; extra=(--set ordering.enabled=false --set ordering.shuffle=true) ;;
    *) echo "unknown variant $variant" >&2; exit 2 ;;
  esac
  if [[ "${RESUME:-0}" == 1 ]]; then
    extra+=(--resume)
    if [[ ! -f "runs/$name/last.pt" && -f "checkpoints/$name.last.pt" ]]; then
      mkdir -p "runs/$name" && cp "checkpoints/$name.last.pt" "runs/$name/last.pt" && cp "stgnit_ros/weights/$name.log.jsonl" "runs/$name/log.jsonl"
    fi
  fi
  for kv in ${SETS:-}; do extra+=(--set "$kv"); done
  if [[ "${INIT:-0}" == 1 || -n "${INIT_FROM:-}" ]]; then
    mkdir -p "runs/$name" && cp "${INIT_FROM:-stgnit_ros/weights}/$name.pt" "runs/$name/init.pt"
    rm -f "runs/$name/last.pt"
    extra+=(--init "runs/$name/init.pt")
  fi
  echo "[$(date +%T)] training $name ($dataset, ${budget[*]:-$minutes min})"
  OMP_NUM_THREADS=1 "$PY" -m stgnit_ros.tools.train --config config/train.yaml --dataset "$dataset" --test-scene "$test_scene" \
    --data-root "$DATA" --out "runs/$name" --quiet --set train.max_minutes="$minutes" "${budget[@]}" "${extra[@]}"
  cp "runs/$name/best.pt" "${WEIGHTS_OUT:-stgnit_ros/weights}/$name.pt"
  cp "runs/$name/log.jsonl" "${WEIGHTS_OUT:-stgnit_ros/weights}/$name.log.jsonl"
  mkdir -p "${CKPT_OUT:-checkpoints}" && cp "runs/$name/last.pt" "${CKPT_OUT:-checkpoints}/$name.last.pt"
  echo "[$(date +%T)] done $name"
done
