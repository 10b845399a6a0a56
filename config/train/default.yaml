# The default model, stgnit_ros/weights/stgnit_all.pt (the node's model_path when empty): trained on every ETH/UCY
# recording and the simulated training scenes. The v3 network: each pedestrian in its own frame (agent_frame), the
# edge radii in every scene (edge_radius_min_pedestrians: 0), from scratch, then a second run warm-started from
# the first (a fresh cosine schedule).
#
#   stgnit-train --config config/train/default.yaml --out runs/stgnit_all
#
# runs the stages below in order, each warm-started from the previous one's best weights (stgnit-train --init:
# a fresh optimiser, learning-rate schedule and budget), and writes this recipe, resolved, into every checkpoint
# (meta["recipe"]). The sections model / ordering / obstacles / train hold every setting (config.py documents
# each); a stage's train entries replace the section's for that stage. Budgets are wall-clock minutes
# (train.lr_schedule: time, the cosine decay spans them), so a run on another machine does a different number of
# epochs. processes: the data-parallel processes the stage ran with (torchrun; the same global batch as one).
family: default
name: stgnit_all
scenes: [all]
model:
  t_obs: 8
  t_pred: 12
  n_en: 9
  n_de: 7
  gru_hidden: 64
  bigru_hidden: 64
  mlp_hidden: 64
  stgcn_kernel: 7
  tecn_kernel: 3
  tecn_layers: 3
  num_modes: 3
  use_codes: true
  compensation: paper
  compensation_bidirectional: false
  adjacency: channelled
  edge_message: true
  mode_head: true
  mode_loss_weight: 0.5
  expected_ade_weight: 0.0
  expected_ade_detach: false
  guess_mode: 1
  guess_loss_weight: 1.0
  obstacle_loss_weight: 0.0
  obstacle_loss_radius: 0.25
  obstacle_loss_substeps: 3
  decoder_skip: true
  velocity_prior: true
  edge_radius: 4.0
  obstacle_edge_radius: 2.0
  edge_radius_min_pedestrians: 0
  agent_frame: true
  agent_scale: 0.5
  anchors: false
  anchor_angle_deg: 16.0
  anchor_learned: false
  anchor_turn: false
  winner: ade
ordering:
  enabled: true
  ad: 1.0
  fd: 0.0
  shuffle: false
obstacles:
  enabled: true
  obstacle_distance: 0.8
  max_obstacle_nodes: 48
  cell_size: 0.4
  stop_at_obstacles: true
train:
  lr: 0.001
  lr_min_ratio: 0.05
  lr_schedule: time
  batch_size: 16
  epochs: 200
  max_steps_per_epoch: null
  seed: 0
  threads: 1
  device: cpu
  augment_rotate: true
  augment_flip: true
  augment_scale: 1.0
  augment_gap_prob: 0.0
  augment_jitter: 0.0
  two_pass: true
  sim_window_stride: 3
  sim_sensor_view: false
  mode: p
  grad_clip: 5.0
  val_every: 1
  ema_decay: 0.0
stages:
  - dataset: eth_ucy+sim
    train: {max_minutes: 25, ema_decay: 0.998, sim_sensor_view: true, max_steps_per_epoch: 400}
  - dataset: eth_ucy+sim
    train: {max_minutes: 25, ema_decay: 0.998, sim_sensor_view: true, max_steps_per_epoch: 400}
# Settings the stages train without and the shipped checkpoint runs with (written into the last stage's best.pt;
# the trained settings stay in meta["trained_config"]), measured on the trained weights (CHANGELOG 2026-12-25, second
# entry; docs/results/diag/run_time_inputs.md): runners seen at a walker's scale in their own frame, and each track's
# jitter smoothed out of its history. The node's smooth_history parameter overrides the latter.
run_time:
  model: {agent_speed_cap: 0.5, smooth_history: true, smooth_accel: 0.03, smooth_deadband: 0.0}
