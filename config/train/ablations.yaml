# The ablations, stgnit_ros/weights/stgnit_<variant>_<scene>.pt on hotel and univ: the v3 network and settings of
# loso.yaml (agent frames, the edge radii in every scene) with one part of the network taken away, trained as the
# first stage of loso.yaml (22 minutes from scratch), so that each is compared with the leave-one-scene-out model's
# first stage at the same budget (docs/results/diag/v3_ablations.md), and with the shipped model (both stages).
#
#   stgnit-train --config config/train/ablations.yaml --variant wo_code --test-scene hotel --out runs/stgnit_wo_code_hotel
#
# wo_code: no observation codes (no observation state anywhere: gaps are plain zero pads); wo_clu: no DBSCAN
# ordering, nodes in a shuffled order (the paper's "w/o clustering"). The v2 ablations' recipe is in git history
# (docs/results/diag/v2/).
extends: loso.yaml
family: ablations
name: stgnit_{variant}_{scene}
scenes: [hotel, univ]
stages:
  - dataset: eth_ucy+sim
    train: {max_minutes: 22, ema_decay: 0.998, sim_window_stride: 18, sim_sensor_view: true, max_steps_per_epoch: 400}
variants:
  wo_code:
    model: {use_codes: false}
  wo_clu:
    ordering: {enabled: false, shuffle: true}
