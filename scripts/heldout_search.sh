#!/usr/bin/env bash
# The policy-search rows of docs/heldout.md: CMA-ES over a zero-initialised linear gain schedule
# on each case's best analytic row (dualarm_gym.experiments.policy_search), 960k env steps each
# (16 generations of 12 candidates x 4 paired training episodes), and on the cabinet the same
# search held 25 cycles (<case>_search_hold.json). Resumable (<out>.state).
#   bash scripts/heldout_search.sh [DEST [BUDGET]]   (default agents/pretrained/heldout 960000)
set -euo pipefail
cd "$(dirname "$0")/.."
dest=${1:-agents/pretrained/heldout}
budget=${2:-960000}
py=.venv/bin/python
for task in table cabinet; do
  env_id=$([ $task = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0)
  for jac in JR JR_prime; do
    case=${task}_${jac}
    kwargs=$($py -c "import json, sys; k = json.load(open(sys.argv[1]))['env_kwargs']
print(json.dumps({'jacobian': sys.argv[2], 'robot': k['robot'], 'gains': k['gains']}))" "$dest/${case}_best/config.json" $jac)
    # the search, and on the cabinet the same search with each decision held 25 cycles (0.2 s)
    for hold in 1 25; do
      if [ $hold = 1 ]; then
        out=$dest/${case}_search.json
      elif [ $task = cabinet ]; then
        out=$dest/${case}_search_hold.json
      else
        continue
      fi
      [ -f "$out" ] && continue
      $py -m dualarm_gym.experiments.policy_search $env_id --env-kwargs "$kwargs" --budget "$budget" \
        --hold $hold --out "$out"
      rm -f "$out.state"
    done
  done
done
