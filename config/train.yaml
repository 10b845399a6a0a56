# One stage with the settings of the default model's last stage (config/train/default.yaml), for measurements and
# screening runs on one dataset: stgnit-train --config config/train.yaml --dataset eth_ucy --test-scene hotel ...
# The shipped models' recipes, stages and all, are config/train/*.yaml.
extends: train/default.yaml
stages: null
train:
  max_minutes: 30
  ema_decay: 0.998
  sim_sensor_view: true
  max_steps_per_epoch: 400
