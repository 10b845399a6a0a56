# The five leave-one-scene-out models, stgnit_ros/weights/stgnit_<scene>.pt: each trained without its test scene
# (ETH/UCY splits) and with the simulated training scenes; the network and settings of default.yaml.
#
#   stgnit-train --config config/train/loso.yaml --test-scene hotel --out runs/stgnit_hotel
#
# Stages as in default.yaml; a train entry given per scene ({scene: value}) takes the test scene's value. The last
# stage takes every eighteenth simulated window (both views), so that ETH/UCY is not outweighed.
extends: default.yaml
family: loso
name: stgnit_{scene}
scenes: [eth, hotel, univ, zara1, zara2]
stages:
  - dataset: eth_ucy+sim
    train: {max_minutes: {eth: 14, hotel: 16, univ: 12, zara1: 10, zara2: 12}}
  - dataset: eth_ucy
    train: {max_minutes: 23}
  - dataset: eth_ucy
    train: {max_minutes: {eth: 17, hotel: 17, univ: 17, zara1: 17, zara2: 10}}
  - dataset: eth_ucy
    train: {max_minutes: 10, ema_decay: 0.998}
  - dataset: eth_ucy+sim
    train: {max_minutes: 22, ema_decay: 0.998, sim_window_stride: 18, sim_sensor_view: true}
