#!/usr/bin/env bash
# The learned rows on top of the strongest fixed controllers (docs/heldout.md): residual PPO on
# each case's best analytic controller (picked on the training conditions by
# scripts/heldout_best_analytic.sh, which runs first), rewarded on MuJoCo's contact force, a
# privileged signal the policy never observes (_best_privileged); the same with a window of its
# last 8 observations as input (memory, train/hyperparams/heldout_history.yml: _best_history);
# rewarded on the F/T reading (_best); and on the contact force alone, no motion term
# (_best_force_only); and contact force with an LSTM (sb3-contrib's RecurrentPPO,
# train/hyperparams/heldout_recurrent.yml: _best_recurrent); and contact force with an asymmetric
# critic that sees the drawn conditions (train/hyperparams/heldout_asymmetric.yml: _best_asymmetric). Each run skips what is done. About 6 min per run, two at a time, on 2 cores.
#   bash scripts/heldout_best_learned.sh [RUNS_DIR [TIMESTEPS]]   (default runs/heldout_best 1000000)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/heldout_best}
steps=${2:-1000000}
dest=agents/pretrained/heldout
py=.venv/bin/python
base() {  # TASK JACOBIAN: the case's best analytic controller on the training conditions (env kwargs, JSON)
  $py -m dualarm_gym.experiments.heldout --best-analytic "$1" "$2"
}
# suffix, reward_force, hyperparameters, reward weights (default: heldout.yml's, force 50, motion 1)
variants=(
  "_best_privileged contact train/hyperparams/heldout.yml"
  "_best_history contact train/hyperparams/heldout_history.yml"
  "_best reading train/hyperparams/heldout.yml"
  "_best_force_only contact train/hyperparams/heldout.yml {\"force\":50.0,\"motion\":0.0,\"action\":0.01}"
  "_best_recurrent contact train/hyperparams/heldout_recurrent.yml"
  "_best_asymmetric contact train/hyperparams/heldout_asymmetric.yml"
)
for variant in "${variants[@]}"; do
  read -r suffix reward hyper weights <<<"$variant"
  for task in table cabinet; do
    env_id=$([ $task = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0)
    for jac in JR JR_prime; do
      name=${task}_${jac}${suffix}
      kwargs=$($py -c "import json, sys; w = {'reward_weights': json.loads(sys.argv[3])} if sys.argv[3] else {}
print(json.dumps({**json.loads(sys.argv[1]), 'reward_force': sys.argv[2], **w}))" "$(base $task $jac)" $reward "${weights:-}")
      if [ ! -f "$runs/$name/model.zip" ]; then
        rm -rf "${runs:?}/$name"
        .venv/bin/dualarm-train $env_id --hyperparams "$hyper" --jacobian $jac \
          --env-kwargs "$kwargs" --timesteps "$steps" --seed 0 --run-dir "$runs/$name" --no-progress
      fi
      mkdir -p "$dest/$name"
      cp "$runs/$name"/{model.zip,vecnormalize.pkl,agent.json,config.json} "$dest/$name/"
    done
  done
done
