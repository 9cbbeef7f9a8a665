#!/usr/bin/env bash
# One perception option, side by side with the others on the same episodes:
#   scripts/experiments/perception_side_by_side.sh NAME "OVERRIDES" SEED [SEED ...]
#   e.g. perception_side_by_side.sh shipped "" 0 1
#        perception_side_by_side.sh mixed "profile.perception_weights=outputs/backbone/backbone_mixed128.pt" 0 1
# For each seed, into outputs/perception/seed<S>/<NAME>/: the quick curriculum's L1 -> L2 with the
# overrides, its Model_L2 evaluated on 2000 episodes of L1 and L2 (eval.json holds the breakdown by
# category x label and by seen pixels), and the passive baseline (L4 stage from that Model_L1)
# evaluated on L1-L4. The training scenes of a stage depend only on the seed, so options differ only
# by what they learn. Resumable: rerun the same command. The table: perception_side_by_side_table.py
set -euo pipefail
cd "$(dirname "$0")/../.."
[ $# -ge 3 ] || { echo "usage: $0 NAME \"OVERRIDES\" SEED [SEED ...]" >&2; exit 2; }
name=$1; read -r -a overrides <<< "$2"; shift 2
PY=.venv/bin/python
for seed in "$@"; do
  rd=outputs/perception/seed$seed/$name
  [ -f "$rd/L12/L2/eval.json" ] || $PY train.py seed="$seed" '~stage@stages.L3' '~stage@stages.L4' run_dir="$rd/L12" \
    "${overrides[@]}" evaluate=true 'test_sets=[L1,L2]' resume=true prune_checkpoints=true
  [ -f "$rd/passive/L4/eval.json" ] || $PY train.py seed="$seed" policy=passive +stage=L4 init_from="$rd/L12/L1/final.pt" \
    run_dir="$rd/passive" "${overrides[@]}" evaluate=true 'test_sets=[L1,L2,L3,L4]' resume=true prune_checkpoints=true
done
