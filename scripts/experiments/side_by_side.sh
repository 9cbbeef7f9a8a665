#!/usr/bin/env bash
# One option of the move-learning stages, side by side with the others on the same episodes:
#   scripts/experiments/side_by_side.sh NAME "OVERRIDES" SEED [SEED ...]
#   e.g. side_by_side.sh paper "" 0 1; side_by_side.sh clipped_linear "profile.reward=clipped_linear" 0 1
# For each seed: the quick curriculum's L1 -> L2 (trained once per seed, shared by every option),
# then L3 -> L4 with the overrides into outputs/irrl/seed<S>/<NAME>/, evaluated on 2000 episodes of
# L2, L3 and L4. The training scenes of a stage depend only on the seed, so options differ only by
# what they learn. Resumable: rerun the same command. The table: scripts/experiments/side_by_side_table.py
# ROEP_SIDE_OUT=DIR puts them under DIR instead (e.g. a new profile's options beside the old ones').
# The shared Model_L2 is the quick reproduction's where there is one (outputs/quick, or $ROEP_OUTPUTS/quick).
# ROEP_SIDE_FROM_L1=1 trains L1 -> L2 with the overrides too, into <NAME>/L12 (an option that changes the
# model's shape, e.g. perception.fusion=detect_where, cannot start from the shared Model_L2);
# ROEP_SIDE_L12=OTHER starts from option OTHER's own Model_L2 (OTHER ran with ROEP_SIDE_FROM_L1=1) and
# adds this option's overrides to L3 and L4 only.
set -euo pipefail
cd "$(dirname "$0")/../.."
[ $# -ge 3 ] || { echo "usage: $0 NAME \"OVERRIDES\" SEED [SEED ...]" >&2; exit 2; }
name=$1; read -r -a overrides <<< "$2"; shift 2
PY=.venv/bin/python
out=${ROEP_SIDE_OUT:-outputs/irrl}
for seed in "$@"; do
  rd=$out/seed$seed/$name
  if [ "${ROEP_SIDE_FROM_L1:-0}" = 1 ]; then
    l12=$rd/L12; own=("${overrides[@]}")
  elif [ -n "${ROEP_SIDE_L12:-}" ]; then
    l12=$out/seed$seed/$ROEP_SIDE_L12/L12; own=()
    [ -f "$l12/L2/final.pt" ] || { echo "error: ROEP_SIDE_L12=$ROEP_SIDE_L12: no $l12/L2/final.pt" >&2; exit 2; }
  else
    l12=$out/seed$seed/L12; own=()
    # the same model, where it was trained already: the reproduction's (so that its own L3 and L4 are
    # the quick default's arm, from the very same Model_L2), else a shipped run's
    for trained in "${ROEP_OUTPUTS:-outputs}/quick" outputs/ship/quick; do
      found=$trained/learned-holdout_none-seed$seed/L2/final.pt
      if [ ! -f "$l12/L2/final.pt" ] && [ -f "$found" ]; then mkdir -p "$l12/L2"; cp "$found" "$l12/L2/final.pt"; fi
    done
  fi
  l2=$l12/L2/final.pt
  [ -f "$l2" ] || $PY train.py seed="$seed" '~stage@stages.L3' '~stage@stages.L4' run_dir="$l12" ${own[@]+"${own[@]}"} \
    evaluate=false resume=true prune_checkpoints=true
  [ -f "$rd/L3/results.json" ] || $PY train.py seed="$seed" +stage=L3 init_from="$l2" run_dir="$rd" "${overrides[@]}" \
    evaluate=false resume=true prune_checkpoints=true
  [ -f "$rd/L4/eval.json" ] || $PY train.py seed="$seed" +stage=L4 run_dir="$rd" "${overrides[@]}" \
    evaluate=true 'test_sets=[L2,L3,L4]' resume=true prune_checkpoints=true
done
