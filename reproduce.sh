#!/usr/bin/env bash
# The project's main job: ./reproduce.sh [--profile smoke|quick|paper] [--device auto|cpu|cuda|cuda:N] [--workers N|auto]
#   [--jobs N|auto] [--curriculum-jobs N|auto] [--ablation] [--harder]
# (defaults: quick, auto = CUDA when there is one, 1 renderer process per run, 1 training run at a
# time with every core (auto: one per core, at most 4: more done per hour, each run slower), auto =
# our curriculum's runs in the same queue; N: they train first, on their own, N at a time; --ablation: Table V as well, what each departure from the paper buys, with
# runs of its own; --harder: Table VI, three and four objects and randomised looks, with runs of its own)
# Sets up the machine, checks the world (the scene generator against the renderer), then trains what
# is missing, evaluates and writes the paper's tables and figures to results/<profile>/.
# Interrupt it at any time and run it again: finished runs are kept, unfinished ones resume, and an
# interrupted evaluation goes on from its next test set.
set -euo pipefail
cd "$(dirname "$0")"
profile=quick
device=auto
workers=1
jobs=1
curriculum_jobs=auto
ablation=()
harder=()
usage="usage: ./reproduce.sh [--profile smoke|quick|paper] [--device auto|cpu|cuda|cuda:N] [--workers N|auto] [--jobs N|auto] [--curriculum-jobs N|auto] [--ablation] [--harder]"
while [ $# -gt 0 ]; do
  case "$1" in
    --profile) profile="${2:-}"; shift 2 || { echo "error: --profile needs a value: smoke, quick or paper" >&2; exit 2; } ;;
    --profile=*) profile="${1#--profile=}"; shift ;;
    --device) device="${2:-}"; shift 2 || { echo "error: --device needs a value: auto, cpu, cuda or cuda:N" >&2; exit 2; } ;;
    --device=*) device="${1#--device=}"; shift ;;
    --workers) workers="${2:-}"; shift 2 || { echo "error: --workers needs a value: N or auto" >&2; exit 2; } ;;
    --workers=*) workers="${1#--workers=}"; shift ;;
    --jobs) jobs="${2:-}"; shift 2 || { echo "error: --jobs needs a value: N or auto" >&2; exit 2; } ;;
    --jobs=*) jobs="${1#--jobs=}"; shift ;;
    --curriculum-jobs) curriculum_jobs="${2:-}"; shift 2 || { echo "error: --curriculum-jobs needs a value: N or auto" >&2; exit 2; } ;;
    --curriculum-jobs=*) curriculum_jobs="${1#--curriculum-jobs=}"; shift ;;
    --ablation) ablation=(--ablation); shift ;;
    --harder) harder=(--harder); shift ;;
    *) echo "error: unknown argument '$1'; $usage" >&2; exit 2 ;;
  esac
done
case "$profile" in
  smoke|quick|paper) ;;
  *) echo "error: --profile '$profile' is not valid; valid choices: smoke, quick, paper" >&2; exit 2 ;;
esac
./scripts/setup.sh
PY=.venv/bin/python
run=(--profile "$profile" --device "$device" --workers "$workers" --jobs "$jobs" --curriculum-jobs "$curriculum_jobs" ${ablation[@]+"${ablation[@]}"} ${harder[@]+"${harder[@]}"})
$PY -m roep.reproduce "${run[@]}" --check  # CUDA where --device asks for it, before any work
start=$(date +%s)
results="${ROEP_RESULTS:-results}"  # ROEP_RESULTS / ROEP_OUTPUTS move results and runs elsewhere (tests)
if [ "$profile" = smoke ]; then
  scenes=50; world="$results/smoke/world"; levels="L3"
else
  scenes=1000; world="$results/world"; levels="L1 L2 L3 L4 L5 L6"
fi
mkdir -p "$world"
echo "[reproduce] verifying the scene generator against the renderer ($scenes scenes per level, $profile's framing)"
$PY -m roep.env.verify --level L1 --level L2 --level L3 --level L4 --level L5 --level L6 --scenes "$scenes" --profile "$profile" \
  --out "$world/verification.json"
[ "$profile" = smoke ] || $PY -m roep.show --catalog --out "$world/objects.png"
for level in $levels; do
  $PY -m roep.show --level "$level" --seed 0 --out "$world/show_$level.png"
done
$PY -m roep.reproduce "${run[@]}"
echo "[reproduce] $profile: done in $(( $(date +%s) - start )) s; $results/$profile/"
