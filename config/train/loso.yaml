# The five leave-one-scene-out models, stgnit_ros/weights/stgnit_<scene>.pt: each trained without its test scene
# (ETH/UCY splits) and with the simulated training scenes; the network and settings of default.yaml.
#
#   stgnit-train --config config/train/loso.yaml --test-scene hotel --out runs/stgnit_hotel
#
# The network and settings of default.yaml; two stages that take every eighteenth simulated window (both views), so
# that ETH/UCY is not outweighed: 22 minutes from scratch, then 18 minutes warm-started from the first stage's best
# weights (a fresh cosine schedule, as default.yaml's second stage). A train entry given per scene ({scene: value})
# takes the test scene's value.
extends: default.yaml
family: loso
name: stgnit_{scene}
scenes: [eth, hotel, univ, zara1, zara2]
stages:
  - dataset: eth_ucy+sim
    train: {max_minutes: 22, ema_decay: 0.998, sim_window_stride: 18, sim_sensor_view: true, max_steps_per_epoch: 400}
  - dataset: eth_ucy+sim
    train: {max_minutes: 18, ema_decay: 0.998, sim_window_stride: 18, sim_sensor_view: true, max_steps_per_epoch: 400}
