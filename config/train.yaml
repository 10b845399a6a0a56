# Training recipe of the shipped weights (stgnit-train --config config/train.yaml; scripts/train_weights.sh).
# Paper: lr 0.001, batch 16, 200 epochs on a GPU. Here: the same lr and batch, up to 200 epochs
# within a wall-clock budget per model (train.max_minutes, set per job by scripts/train_weights.sh),
# with the cosine decay of the learning rate spanning that budget (lr_schedule: time).
# Shipped weights: round 1 on ETH/UCY + simulated scenes (--dataset eth_ucy+sim), round 2 the
# leave-one-scene-out models and ablations warm-started (--init) on ETH/UCY alone (README "Training").
# Network: the paper's equations (compensation GRU_HDV/FC_HDV, channelled adjacency) plus our
# measured additions (README "Training", docs/design-choices.md).
model:
  n_en: 9
  n_de: 7
  gru_hidden: 64
  bigru_hidden: 64
  num_modes: 3
  use_codes: true
  compensation: paper
  compensation_bidirectional: false
  adjacency: channelled
  edge_message: true
  mode_head: true
  mode_loss_weight: 0.5
  expected_ade_weight: 0.0   # measured: 1.0 worse on hotel (docs/results/diag)
  # The single guess: mode 1 (the central mode of the shipped models) also trained with its own ADE
  # on every pedestrian, published first (docs/results/diag: a separate guess head was worse).
  guess_mode: 1
  guess_loss_weight: 1.0
  # Option, off: a penalty on predicted points within obstacle_loss_radius of an obstacle node (measured in
  # round 7 on the default model: weight 1 left the network's own share in occupied cells level, weight 10 cost
  # 8 % of validation minADE_3; docs/results/diag "Round 7").
  obstacle_loss_weight: 0.0
  obstacle_loss_radius: 0.25
  obstacle_loss_substeps: 3
  decoder_skip: true     # measured: runs/sweep (docs/design-choices.md)
  velocity_prior: true   # measured: without it 0.90 vs 0.38 m validation minADE_3 after one epoch
  # Crowded training scenes (24+ pedestrians) get the node's edge limits: 4 m between pedestrians,
  # 2 m to obstacle nodes (docs/speed.md: no measurable accuracy cost, far fewer edges).
  edge_radius: 4.0
  obstacle_edge_radius: 2.0
  edge_radius_min_pedestrians: 24
ordering:
  enabled: true
  ad: 1.0
  fd: 0.0   # measured: 3-4 % better on univ (first network), equal on hotel (runs/sweep A vs C)
obstacles:
  enabled: true
  obstacle_distance: 0.8
  max_obstacle_nodes: 48
  cell_size: 0.4
train:
  lr: 0.001
  lr_schedule: time
  batch_size: 16
  epochs: 200
  max_minutes: 30
  threads: 1
  seed: 0
  augment_rotate: true
  augment_flip: true
  augment_gap_prob: 0.0
  two_pass: true
  sim_window_stride: 3   # every 3rd simulated window (with --dataset eth_ucy+sim)
  # Round 7 (the default model, the only one trained on the simulated scenes): their windows also as the
  # sensor sees them (p-c: occlusion gaps), as the node gets them (docs/results/diag "Round 7").
  sim_sensor_view: true
  mode: p
  # Round 4: validate and ship the moving average of the weights (measured: docs/results/diag "Round 4").
  ema_decay: 0.998
  augment_scale: 1.0   # option, off: 1.5 measured better on eth, worse on hotel (docs/results/diag "Round 4")
