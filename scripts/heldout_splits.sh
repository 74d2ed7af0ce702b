#!/usr/bin/env bash
# The two test splits of the learned-versus-fixed comparison (docs/heldout.md): the extrapolation
# split (split heldout, seeds 1000-1029: the outer 20 % of every condition's range) and the
# in-distribution split (split indist, seeds 2000-2029: fresh draws of the training ranges from a
# stream of their own). The per-condition oracle is searched on each split's own episodes
# (baselines/oracle_<task>_<jacobian>_best_indist.json, from the best constant residual; the
# extrapolation split's is baselines/oracle_<task>_<jacobian>_best.json, scripts/heldout_best_analytic.sh).
# The tables: scripts/heldout_tables.sh, or `dualarm-eval --heldout` for every shipped row.
#   bash scripts/heldout_splits.sh [DEST]     (default agents/pretrained/heldout)
set -euo pipefail
cd "$(dirname "$0")/.."
dest=${1:-agents/pretrained/heldout}
py=.venv/bin/python
episodes() {  # TASK JACOBIAN SPLIT: the episodes' env kwargs on the case's best analytic row (JSON)
  $py -c "import json, sys; from dualarm_gym.experiments.heldout import HELDOUT_ENV as e
k = json.load(open(sys.argv[1]))['env_kwargs']
print(json.dumps({**e, 'jacobian': sys.argv[2], 'split': sys.argv[3], 'robot': k['robot'], 'gains': k['gains']}))" \
    "$dest/${1}_${2}_best/config.json" "$2" "$3"
}
for task in table cabinet; do
  env_id=$([ $task = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0)
  for jac in JR JR_prime; do
    out=$dest/baselines/oracle_${task}_${jac}_best_indist.json
    [ -f "$out" ] || $py -m dualarm_gym.experiments.baselines $env_id --env-kwargs "$(episodes $task $jac indist)" \
      --oracle --seeds 2000-2029 --budget 30000 --start "$dest/baselines/constant_${task}_${jac}_best.json" --out "$out"
  done
done
rm -f "$dest"/baselines/*.state
