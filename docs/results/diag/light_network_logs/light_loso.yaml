# The light network (screen arm N) with the first stage of loso.yaml: the full-budget check before retraining.
extends: ../../../../config/train/loso.yaml
family: light
name: light_{scene}
model: {edge_gru_hidden: 16, bigru_hidden: 32}
stages:
  - dataset: eth_ucy+sim
    train: {max_minutes: 22, ema_decay: 0.998, sim_window_stride: 18, sim_sensor_view: true, max_steps_per_epoch: 400}
