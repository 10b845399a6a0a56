#!/usr/bin/env bash
# Regenerate the bundled replay bags in bags/ (simulated scenes only: no shared data is copied).
# Each bag: a JuPedSim scene -> STCrowd-format annotation + LiDAR frames -> stgnit-convert stcrowd path,
# egocentric occlusion from the LiDAR at the origin (20 m range, 360 degrees), 90 s at 2.5 Hz.
# Deterministic: same code and wheels (requirements-sim.txt), same bytes.
# Usage: scripts/make_bags.sh            rewrite bags/<name>/ and bags/SHA256SUMS
#        scripts/make_bags.sh --check    regenerate into a temporary folder and compare with bags/SHA256SUMS
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
#        name         layout  simulation seed
SCENES=("sim_columns columns 1" "sim_doorway doorway 2" "sim_kiosk kiosk 3")

generate() {
  local dest=$1
  mkdir -p "$dest"
  for scene in "${SCENES[@]}"; do
    read -r name layout seed <<<"$scene"
    "$PY" -m stgnit_ros.bags.convert simulate --layout "$layout" --sim-seed "$seed" --duration 90 \
      --sensor origin --range 20 --fov 360 --out "$dest/$name" --force
    echo
  done
  (cd "$dest" && find sim_* -type f | LC_ALL=C sort | xargs sha256sum) >"$dest/SHA256SUMS"
}

if [[ "${1:-}" == "--check" ]]; then
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' EXIT
  generate "$tmp" >/dev/null
  if diff -u bags/SHA256SUMS "$tmp/SHA256SUMS"; then
    echo "bags/ is up to date: regenerated bags are bit-identical"
  else
    echo "bags/ differs from a fresh generation" >&2
    exit 1
  fi
else
  generate bags
  du -sh bags/sim_*
fi
