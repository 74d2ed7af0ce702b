#!/usr/bin/env bash
# The per-condition oracle distilled (docs/heldout.md, dualarm_gym/experiments/distill.py): on each
# case's best analytic row (picked on the training conditions; scripts/heldout_best_analytic.sh runs
# first), the best held action after a 0.32 s probe searched on 80 training conditions (30k env
# steps each), 16 shared candidate actions scored on each of them, then a ridge model and a
# neighbour model of the probe's features, the one to keep picked on 30 other training conditions:
# baselines/distilled_<task>_<jacobian>_best.json. Each case resumes where it stopped. Two cases
# at a time; about 40 min on 2 cores.
#   bash scripts/heldout_distilled.sh [DEST]     (default agents/pretrained/heldout)
set -euo pipefail
cd "$(dirname "$0")/.."
dest=${1:-agents/pretrained/heldout}
py=.venv/bin/python
mkdir -p "$dest/baselines"
case_kwargs() {  # TASK JACOBIAN: the training episodes' env kwargs on the case's best analytic row (JSON)
  $py -c "import json, sys; from dualarm_gym.experiments.heldout import HELDOUT_ENV as e
print(json.dumps({**e, 'jacobian': sys.argv[2], 'split': 'train', **json.loads(sys.argv[1])}))" \
    "$($py -m dualarm_gym.experiments.heldout --best-analytic "$1" "$2")" "$2"
}
one_task() {  # TASK: its two Jacobians, one after the other
  local env_id=$([ "$1" = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0) jac kwargs
  for jac in JR JR_prime; do
    kwargs=$(case_kwargs "$1" $jac)
    out=$dest/baselines/distilled_$1_${jac}_best.json
    [ -f "$out" ] || $py -m dualarm_gym.experiments.distill $env_id --env-kwargs "$kwargs" \
      --seeds 0-79 --validation-seeds 500-529 --budget 30000 --out "$out"
  done
}
one_task table & a=$!
one_task cabinet & b=$!
wait $a && wait $b
