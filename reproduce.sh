#!/usr/bin/env bash
# The project's main job: ./reproduce.sh [--profile smoke|quick|paper]   (default: quick)
# Sets up the machine, checks the world (the scene generator against the renderer), then trains what
# is missing, evaluates and writes the paper's tables and figures to results/<profile>/.
# Interrupt it at any time and run it again: finished runs are kept, unfinished ones resume.
set -euo pipefail
cd "$(dirname "$0")"
profile=quick
while [ $# -gt 0 ]; do
  case "$1" in
    --profile) profile="${2:-}"; shift 2 || { echo "error: --profile needs a value: smoke, quick or paper" >&2; exit 2; } ;;
    --profile=*) profile="${1#--profile=}"; shift ;;
    *) echo "error: unknown argument '$1'; usage: ./reproduce.sh [--profile smoke|quick|paper]" >&2; exit 2 ;;
  esac
done
case "$profile" in
  smoke|quick|paper) ;;
  *) echo "error: --profile '$profile' is not valid; valid choices: smoke, quick, paper" >&2; exit 2 ;;
esac
./scripts/setup.sh
PY=.venv/bin/python
start=$(date +%s)
results="${ROEP_RESULTS:-results}"  # ROEP_RESULTS / ROEP_OUTPUTS move results and runs elsewhere (tests)
if [ "$profile" = smoke ]; then
  scenes=50; world="$results/smoke/world"; levels="L3"
else
  scenes=1000; world="$results/world"; levels="L1 L2 L3 L4"
fi
mkdir -p "$world"
echo "[reproduce] verifying the scene generator against the renderer ($scenes scenes per level)"
$PY -m roep.env.verify --level L1 --level L2 --level L3 --level L4 --scenes "$scenes" --out "$world/verification.json"
[ "$profile" = smoke ] || $PY -m roep.show --catalog --out "$world/objects.png"
for level in $levels; do
  $PY -m roep.show --level "$level" --seed 0 --out "$world/show_$level.png"
done
$PY -m roep.reproduce --profile "$profile"
echo "[reproduce] $profile: done in $(( $(date +%s) - start )) s; $results/$profile/"
