#!/usr/bin/env bash
# The learned rows on top of the strongest fixed controllers (docs/heldout.md): residual PPO on
# each case's best analytic controller (picked on the training conditions by
# scripts/heldout_best_analytic.sh, which runs first), rewarded on the F/T reading (_best) or on
# MuJoCo's contact force, a privileged signal the policy never observes (_best_privileged).
# Each run skips what is done. About 4 min per run on 2 cores.
#   bash scripts/heldout_best_learned.sh [RUNS_DIR [TIMESTEPS]]   (default runs/heldout_best 1000000)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/heldout_best}
steps=${2:-1000000}
dest=agents/pretrained/heldout
py=.venv/bin/python
base() {  # TASK JACOBIAN: the case's best analytic controller on the training conditions (env kwargs, JSON)
  $py - "$@" <<'PY'
import json, sys
from dualarm_gym.experiments.heldout import ANALYTIC
task, jac = sys.argv[1:]
case = json.load(open("results/heldout_analytic_train/report.json"))["cases"][f"{task} {jac}"]
means = {r: s["force_rmse"]["mean"] for r, s in case["summaries"].items() if r in ANALYTIC}
print(json.dumps(ANALYTIC[min(means, key=means.get)]))
PY
}
for reward in contact reading; do
  suffix=$([ $reward = reading ] && echo _best || echo _best_privileged)
  for task in table cabinet; do
    env_id=$([ $task = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0)
    for jac in JR JR_prime; do
      name=${task}_${jac}${suffix}
      kwargs=$($py -c "import json, sys; print(json.dumps({**json.loads(sys.argv[1]), 'reward_force': sys.argv[2]}))" \
        "$(base $task $jac)" $reward)
      if [ ! -f "$runs/$name/model.zip" ]; then
        rm -rf "${runs:?}/$name"
        .venv/bin/dualarm-train $env_id --hyperparams train/hyperparams/heldout.yml --jacobian $jac \
          --env-kwargs "$kwargs" --timesteps "$steps" --seed 0 --run-dir "$runs/$name" --no-progress
      fi
      mkdir -p "$dest/$name"
      cp "$runs/$name"/{model.zip,vecnormalize.pkl,agent.json,config.json} "$dest/$name/"
    done
  done
done
