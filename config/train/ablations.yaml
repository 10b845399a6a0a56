# The ablations, stgnit_ros/weights/stgnit_<variant>_<scene>.pt on hotel and univ: the leave-one-scene-out recipe
# of the earlier network (v2: inputs around the scene's centroid, the edge radii from 24 pedestrians on) with one part
# of the network taken away; self-contained, since the shipped leave-one-scene-out models (loso.yaml) are the v3
# network. They are compared with the v2 models they were trained beside (docs/results/diag/v2/).
#
#   stgnit-train --config config/train/ablations.yaml --variant wo_code --test-scene hotel --out runs/stgnit_wo_code_hotel
#
# wo_code: no observation codes (no observation state anywhere); wo_clu: no DBSCAN ordering, nodes in a shuffled
# order (the paper's "w/o clustering").
family: ablations
name: stgnit_{variant}_{scene}
scenes: [hotel, univ]
model: {t_obs: 8, t_pred: 12, n_en: 9, n_de: 7, gru_hidden: 64, bigru_hidden: 64, mlp_hidden: 64, stgcn_kernel: 7, tecn_kernel: 3,
  tecn_layers: 3, num_modes: 3, use_codes: true, compensation: paper, compensation_bidirectional: false, adjacency: channelled,
  edge_message: true, mode_head: true, mode_loss_weight: 0.5, expected_ade_weight: 0.0, expected_ade_detach: false, guess_mode: 1,
  guess_loss_weight: 1.0, obstacle_loss_weight: 0.0, obstacle_loss_radius: 0.25, obstacle_loss_substeps: 3, decoder_skip: true,
  velocity_prior: true, edge_radius: 4.0, obstacle_edge_radius: 2.0, edge_radius_min_pedestrians: 24, agent_frame: false,
  agent_scale: 0.5, anchors: false, anchor_angle_deg: 16.0, anchor_learned: false, anchor_turn: false, winner: ade}
ordering: {enabled: true, ad: 1.0, fd: 0.0, shuffle: false}
obstacles: {enabled: true, obstacle_distance: 0.8, max_obstacle_nodes: 48, cell_size: 0.4, stop_at_obstacles: true}
train: {lr: 0.001, lr_min_ratio: 0.05, lr_schedule: time, batch_size: 16, epochs: 200, max_steps_per_epoch: null, seed: 0,
  threads: 1, device: cpu, augment_rotate: true, augment_flip: true, augment_scale: 1.0, augment_gap_prob: 0.0, augment_jitter: 0.0,
  two_pass: true, sim_window_stride: 3, sim_sensor_view: false, mode: p, grad_clip: 5.0, val_every: 1, ema_decay: 0.0}
stages:
- dataset: eth_ucy+sim
  train:
    max_minutes: {eth: 14, hotel: 16, univ: 12, zara1: 10, zara2: 12}
- dataset: eth_ucy
  train: {max_minutes: 23}
- dataset: eth_ucy
  train:
    max_minutes: {eth: 17, hotel: 17, univ: 17, zara1: 17, zara2: 10}
- dataset: eth_ucy
  train: {max_minutes: 10, ema_decay: 0.998}
- dataset: eth_ucy+sim
  train: {max_minutes: 22, ema_decay: 0.998, sim_window_stride: 18, sim_sensor_view: true}
variants:
  wo_code:
    model: {use_codes: false}
  wo_clu:
    ordering: {enabled: false, shuffle: true}
