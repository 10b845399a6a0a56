# The ablations, stgnit_ros/weights/stgnit_<variant>_<scene>.pt on hotel and univ: the leave-one-scene-out recipe
# (loso.yaml) with one part of the network taken away.
#
#   stgnit-train --config config/train/ablations.yaml --variant wo_code --test-scene hotel --out runs/stgnit_wo_code_hotel
#
# wo_code: no observation codes (no observation state anywhere); wo_clu: no DBSCAN ordering, nodes in a shuffled
# order (the paper's "w/o clustering").
extends: loso.yaml
family: ablations
name: stgnit_{variant}_{scene}
scenes: [hotel, univ]
variants:
  wo_code:
    model: {use_codes: false}
  wo_clu:
    ordering: {enabled: false, shuffle: true}
