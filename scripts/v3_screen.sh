#!/usr/bin/env bash
# The v3 screen (docs/results/diag/v3_screen.md): each arm trained on hotel's leave-one-scene-out training split
# (ETH/UCY only) for the same fixed number of optimiser steps (3 x 120 batches of 16, cosine rate over them, no moving
# average), two seeds, one thread, nice 15. Usage: scripts/v3_screen.sh ARM [ARM ...] (arms below); logs under
# runs/v3_screen/<arm>_s<seed>/ and copied to docs/results/diag/v3_screen/. EPOCHS=N: N x 120 steps (default 3).
set -euo pipefail
cd "$(dirname "$0")/.."
declare -A ARMS=(
  [A_v2]=""
  [B_anchors]="--set model.anchors=true"
  [C_agent]="--set model.agent_frame=true"
  [D_both]="--set model.anchors=true --set model.agent_frame=true"
  [E_both_jitter]="--set model.anchors=true --set model.agent_frame=true --set train.augment_jitter=0.05"
  [F_both_turn]="--set model.anchors=true --set model.agent_frame=true --set model.anchor_turn=true"
  [G_v2_jitter]="--set train.augment_jitter=0.05"
  [H_agent_jitter]="--set model.agent_frame=true --set train.augment_jitter=0.05"
  [H_agent_jitter2]="--set model.agent_frame=true --set train.augment_jitter=0.02"
  [I_both_720]="--set model.anchors=true --set model.agent_frame=true"  # with EPOCHS=6: twice the steps
  [J_v2_720]=""  # with EPOCHS=6
  [K_agent_720]="--set model.agent_frame=true"  # with EPOCHS=6
  [L_agent_radius]="--set model.agent_frame=true --set model.edge_radius_min_pedestrians=0"  # edge radius in every scene
  # lighter networks for the node's tick (the speed issue): the v3 network (L) with a smaller edge GRU / decoder Bi-GRU
  [M_edge16]="--set model.agent_frame=true --set model.edge_radius_min_pedestrians=0 --set model.edge_gru_hidden=16"
  # anchors on the modes other than the single guess (the guess decodes from the two-point velocity as in L)
  [O_anchor_others]="--set model.agent_frame=true --set model.edge_radius_min_pedestrians=0 --set model.anchors=true --set model.anchor_lead=false"
  [N_edge16_dec32]="--set model.agent_frame=true --set model.edge_radius_min_pedestrians=0 --set model.edge_gru_hidden=16 --set model.bigru_hidden=32"
  # N with the node GRU and the decoder MLP at 32 as well (every width halved but the embeddings)
  [P_all32_edge16]="--set model.agent_frame=true --set model.edge_radius_min_pedestrians=0 --set model.gru_hidden=32 --set model.edge_gru_hidden=16 --set model.bigru_hidden=32 --set model.mlp_hidden=32"
  # the v3 network (L) trained on smoothed histories (model.smooth_history: core/smoothing.py in training and at run
  # time), and with 5 cm jitter augmentation before the smoothing (a tracker's noise, smoothed as the node does)
  # L again (its checkpoints are needed to score it with smoothing applied at run time only: Q_L_rerun_rtsmooth)
  [Q_L_rerun]="--set model.agent_frame=true --set model.edge_radius_min_pedestrians=0"
  [R_smooth]="--set model.agent_frame=true --set model.edge_radius_min_pedestrians=0 --set model.smooth_history=true"
  [S_smooth_jitter]="--set model.agent_frame=true --set model.edge_radius_min_pedestrians=0 --set model.smooth_history=true --set train.augment_jitter=0.05"
)
# Every arm starts from the v2 network (config/train.yaml is the v3 recipe now) and changes what it names.
V2="--set model.agent_frame=false --set model.edge_radius_min_pedestrians=24"
SEEDS=${SEEDS:-"0 1"}
mkdir -p runs/v3_screen
for arm in "$@"; do
  for s in $SEEDS; do
    out=runs/v3_screen/${arm}_s$s
    [ -f "$out/summary.json" ] && continue
    # shellcheck disable=SC2086
    nice -n 15 .venv/bin/python -m stgnit_ros.tools.train --config config/train.yaml --dataset eth_ucy --test-scene hotel \
      --out "$out" --seed "$s" --quiet $V2 ${ARMS[$arm]} \
      --set train.epochs=${EPOCHS:-3} --set train.max_steps_per_epoch=120 --set train.lr_schedule=epochs --set train.ema_decay=0.0 \
      --set train.max_minutes=60 --set train.threads=1 > "$out.out" 2>&1
    mkdir -p docs/results/diag/v3_screen
    cp "$out/log.jsonl" "docs/results/diag/v3_screen/${arm}_s$s.log.jsonl"
  done
done
