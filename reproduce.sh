#!/usr/bin/env bash
# The project's main job. For now it rebuilds the world's evidence: the generator verified against
# the renderer's segmentation and one picture of every level. The paper's tables follow in later work.
set -euo pipefail
cd "$(dirname "$0")"
./scripts/setup.sh
PY=.venv/bin/python
out=results/world
mkdir -p "$out"
start=$(date +%s)
echo "[reproduce] verifying the scene generator against the renderer (1000 scenes per level)"
$PY -m roep.env.verify --level L1 --level L2 --level L3 --level L4 --scenes 1000 --out "$out/verification.json"
$PY -m roep.show --catalog --out "$out/objects.png"
for level in L1 L2 L3 L4; do
  $PY -m roep.show --level "$level" --seed 0 --out "$out/show_$level.png"
done
echo "[reproduce] done in $(( $(date +%s) - start )) s: $out/"
