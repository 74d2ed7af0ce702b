#!/usr/bin/env bash
# Residual PPO trained on the score (train/hyperparams/score.yml; docs/heldout.md): each case's
# best analytic row as the base (the robot side and gains of the shipped _best rows, picked on the
# training conditions by scripts/heldout_best_analytic.sh), three training seeds each, every run's
# best/ chosen on the same 8 validation episodes of the training conditions with the zero action
# as a candidate; then the seed whose best/ scores best there is shipped as <case>_score
# (python -m dualarm_gym.experiments.select). Each run skips what is done and resumes what is not.
# HYPER=score_hold.yml SUFFIX=_score_hold: the slower residual (a decision held 5 cycles), shipped
# as <case>_score_hold.
#   [HYPER=F SUFFIX=S] bash scripts/heldout_score.sh [RUNS_DIR [TIMESTEPS]]
#   (defaults: score.yml, _score, runs/heldout<SUFFIX>, the file's n_timesteps)
set -euo pipefail
cd "$(dirname "$0")/.."
hyper=${HYPER:-score.yml}
suffix=${SUFFIX:-_score}
runs=${1:-runs/heldout$suffix}
steps=${2:-}
dest=agents/pretrained/heldout
py=.venv/bin/python
for task in table cabinet; do
  env_id=$([ $task = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0)
  for jac in JR JR_prime; do
    case=${task}_${jac}
    base=$($py -c "import json, sys; k = json.load(open(sys.argv[1]))['env_kwargs']
print(json.dumps({'robot': k['robot'], 'gains': k['gains']}))" "$dest/${case}_best/config.json")
    for seed in 0 1 2; do
      run=$runs/${case}_s$seed
      if [ -f "$run/config.json" ] && [ ! -f "$run/model.zip" ]; then
        .venv/bin/dualarm-train --resume "$run" --no-progress
      elif [ ! -f "$run/model.zip" ]; then
        .venv/bin/dualarm-train $env_id --hyperparams train/hyperparams/$hyper --jacobian $jac \
          --env-kwargs "$base" ${steps:+--timesteps "$steps"} --seed $seed --run-dir "$run" --no-progress
      fi
    done
    $py -m dualarm_gym.experiments.select "$runs/${case}_s0" "$runs/${case}_s1" "$runs/${case}_s2" \
      --out "$dest/${case}$suffix"
  done
done
