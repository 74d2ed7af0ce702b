#!/usr/bin/env bash
# The strongest fixed controllers of the held-out table (docs/heldout.md): the analytic rows run on
# the training conditions pick each case's best analytic controller (the held-out episodes play no
# part in the choice); the best constant residual and the per-condition oracle are then searched
# again on top of it (baselines/constant_<task>_<jacobian>_best.json, oracle_..._best.json). Each
# step skips what is done, so a rerun resumes. About 25 min on 2 cores.
#   bash scripts/heldout_best_analytic.sh [DEST]     (default agents/pretrained/heldout)
set -euo pipefail
cd "$(dirname "$0")/.."
dest=${1:-agents/pretrained/heldout}
py=.venv/bin/python
empty=$(mktemp -d)
trap 'rm -rf "$empty"' EXIT
train_table=results/heldout_analytic_train
$py -m dualarm_gym.experiments.heldout --dir "$empty" --split train --out $train_table >/dev/null
mkdir -p "$dest/baselines"
episodes() {  # TASK JACOBIAN SPLIT: the episodes' env kwargs on the case's best analytic controller (JSON)
  $py -c "import json, sys; from dualarm_gym.experiments.heldout import HELDOUT_ENV as e
print(json.dumps({**e, 'jacobian': sys.argv[2], 'split': sys.argv[3], **json.loads(sys.argv[1])}))" \
    "$($py -m dualarm_gym.experiments.heldout --best-analytic "$1" "$2")" "$2" "$3"
}
for task in table cabinet; do
  env_id=$([ $task = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0)
  for jac in JR JR_prime; do
    const=$dest/baselines/constant_${task}_${jac}_best.json
    [ -f "$const" ] || $py -m dualarm_gym.experiments.baselines $env_id --env-kwargs "$(episodes $task $jac train)" \
      --seeds 0-5 --budget 400000 --objective force_rmse --out "$const"
    $py -m dualarm_gym.experiments.baselines $env_id --env-kwargs "$(episodes $task $jac heldout)" --oracle \
      --seeds 1000-1029 --budget 30000 --start "$const" --out "$dest/baselines/oracle_${task}_${jac}_best.json"
  done
done
rm -f "$dest"/baselines/*.state
