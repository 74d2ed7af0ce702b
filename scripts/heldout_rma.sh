#!/usr/bin/env bash
# The RMA rows of the held-out comparison (docs/heldout.md): on each case's best analytic
# controller (scripts/heldout_best_analytic.sh picks it on the training conditions), first an RMA
# teacher, residual PPO whose policy sees the drawn conditions through an 8-value encoder
# (train/hyperparams/heldout_teacher.yml, contact-force reward, 1M env steps); then its student,
# which infers that encoding from its last 32 observations and actions, trained by regression on
# its own rollouts of the training conditions (python -m dualarm_gym.agents.adaptation). Each
# step skips what is done, and the student resumes an interrupted run.
#   bash scripts/heldout_rma.sh [RUNS_DIR [TIMESTEPS]]   (default runs/heldout_best 1000000)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/heldout_best}
steps=${2:-1000000}
dest=agents/pretrained/heldout
py=.venv/bin/python
for task in table cabinet; do
  env_id=$([ $task = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0)
  for jac in JR JR_prime; do
    teacher=$runs/${task}_${jac}_best_teacher
    kwargs=$($py -c "import json, sys; print(json.dumps({**json.loads(sys.argv[1]), 'reward_force': 'contact'}))" \
      "$($py -m dualarm_gym.experiments.heldout --best-analytic $task $jac)")
    if [ ! -f "$teacher/model.zip" ]; then
      rm -rf "${teacher:?}"
      .venv/bin/dualarm-train $env_id --hyperparams train/hyperparams/heldout_teacher.yml --jacobian $jac \
        --env-kwargs "$kwargs" --timesteps "$steps" --seed 0 --run-dir "$teacher" --no-progress
    fi
    student=$runs/${task}_${jac}_best_rma
    $py -m dualarm_gym.agents.adaptation --teacher "$teacher" --out "$student" --seed 0
    mkdir -p "$dest/${task}_${jac}_best_rma"
    cp "$student"/{model.zip,vecnormalize.pkl,agent.json,adaptation.pt,config.json} "$dest/${task}_${jac}_best_rma/"
    cp "$teacher/config.json" "$dest/${task}_${jac}_best_rma/teacher_config.json"  # its sessions and seeds
  done
done
