#!/usr/bin/env bash
# Measurement runs for design choices (not shipped): augmentation and the DBSCAN velocity weight.
# Usage: scripts/train_variants.sh SCENE:VARIANT ...  with VARIANT in no_aug, no_gap_aug, fd0, vprior
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
DATA=${DATA:-../shared/data}
for job in "$@"; do
  scene=${job%%:*}; variant=${job#*:}
  case "$variant" in
    no_aug) extra=(--set train.augment_rotate=false --set train.augment_flip=false --set train.augment_gap_prob=0.0) ;;
    no_gap_aug) extra=(--set train.augment_gap_prob=0.0) ;;
    fd0) extra=(--set ordering.fd=0.0) ;;
    vprior) extra=(--set model.velocity_prior=true) ;;
    *) echo "unknown variant $variant" >&2; exit 2 ;;
  esac
  name="variant_${variant}_${scene}"
  echo "[$(date +%T)] training $name"
  "$PY" -m stgnit_ros.tools.train --config config/train.yaml --test-scene "$scene" --data-root "$DATA" --out "runs/$name" --quiet "${extra[@]}"
  cp "runs/$name/best.pt" "${VARIANTS_OUT:-runs}/$name.pt"
  echo "[$(date +%T)] done $name"
done
