#!/usr/bin/env bash
# Everything behind the held-out comparison (docs/heldout.md), from nothing: the twelve PPO runs,
# the four best constant residuals, the four per-condition oracles, then the evaluation and the
# model cards. Each step skips what is done, so a rerun resumes. About 2 h on 2 cores.
#   bash scripts/heldout_pipeline.sh [RUNS_DIR]     (default runs/heldout)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/heldout}
dest=agents/pretrained/heldout
mkdir -p "$runs" "$dest/baselines"
py=.venv/bin/python
env_kwargs() {  # JACOBIAN SPLIT: the episodes of train/hyperparams/heldout.yml (the reward aside)
  echo "{\"jacobian\": \"$1\", \"gains\": \"tuned\", \"control_hz\": 125, \"episode_seconds\": 10, \"robot\": \"fri\", \"conditions\": \"all\", \"split\": \"$2\"}"
}
for task in table cabinet; do
  env_id=$([ $task = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0)
  for jac in JR JR_prime; do
    for mode in gains impedance delta_pose; do
      name=${task}_${jac}$([ $mode = gains ] && echo "" || echo "_$mode")
      if [ ! -f "$runs/$name/model.zip" ]; then
        rm -rf "${runs:?}/$name"
        .venv/bin/dualarm-train $env_id --hyperparams train/hyperparams/heldout.yml --jacobian $jac \
          --env-kwargs "{\"action_mode\": \"$mode\"}" --seed 0 --run-dir "$runs/$name" --no-progress
      fi
      mkdir -p "$dest/$name"
      cp "$runs/$name"/{model.zip,vecnormalize.pkl,agent.json,config.json} "$dest/$name/"
    done
    const=$dest/baselines/constant_${task}_${jac}.json
    [ -f "$const" ] || $py -m dualarm_gym.baselines $env_id --env-kwargs "$(env_kwargs $jac train)" \
      --seeds 0-5 --budget 400000 --objective force_rmse --out "$const"
    oracle=$dest/baselines/oracle_${task}_${jac}.json
    $py -m dualarm_gym.baselines $env_id --env-kwargs "$(env_kwargs $jac heldout)" --oracle \
      --seeds 1000-1029 --budget 30000 --start "$const" --out "$oracle"
  done
done
rm -f "$dest"/baselines/*.state
$py -m dualarm_gym.heldout --cards --video     # results/heldout/table.md, the model cards, the videos
# The diagnostic no_ft_offset (docs/heldout.md): the same episodes with no F/T bias and no
# tool-mass error; the policies and constants as they are, the oracle searched again on them.
diag=no_ft_offset
diag_kwargs() {  # JACOBIAN: the held-out episodes with the diagnostic's conditions
  $py -c "import json, sys; from dualarm_gym.heldout import HELDOUT_ENV, diagnostic_conditions as d
print(json.dumps({**HELDOUT_ENV, 'jacobian': sys.argv[1], 'conditions': d(sys.argv[2])}))" "$1" $diag
}
for task in table cabinet; do
  env_id=$([ $task = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0)
  for jac in JR JR_prime; do
    $py -m dualarm_gym.baselines $env_id --env-kwargs "$(diag_kwargs $jac)" --oracle --seeds 1000-1029 \
      --budget 30000 --start "$dest/baselines/constant_${task}_${jac}.json" \
      --out "$dest/baselines/oracle_${task}_${jac}_$diag.json"
  done
done
$py -m dualarm_gym.heldout --diagnostic $diag   # results/heldout_no_ft_offset/table.md
# ... and everything made again on the diagnostic's own training conditions (the same PPO,
# searches and budgets; the oracle is the one above): does learning find the room there?
made=$dest/$diag
mkdir -p "$made/baselines"
diag_train() {  # JACOBIAN: the training split of the diagnostic's conditions, as a policy's env kwargs
  $py -c "import json, sys; from dualarm_gym.heldout import diagnostic_conditions as d
print(json.dumps({'jacobian': sys.argv[1], 'conditions': d(sys.argv[2])}))" "$1" $diag
}
for task in table cabinet; do
  env_id=$([ $task = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0)
  for jac in JR JR_prime; do
    for mode in gains impedance delta_pose; do
      name=${task}_${jac}$([ $mode = gains ] && echo "" || echo "_$mode")
      if [ ! -f "$runs/$diag/$name/model.zip" ]; then
        rm -rf "${runs:?}/$diag/$name"
        kw=$($py -c "import json, sys; print(json.dumps({**json.loads(sys.argv[1]), 'action_mode': sys.argv[2]}))" \
          "$(diag_train $jac)" $mode)
        .venv/bin/dualarm-train $env_id --hyperparams train/hyperparams/heldout.yml --jacobian $jac \
          --env-kwargs "$kw" --seed 0 --run-dir "$runs/$diag/$name" --no-progress
      fi
      mkdir -p "$made/$name"
      cp "$runs/$diag/$name"/{model.zip,vecnormalize.pkl,agent.json,config.json} "$made/$name/"
    done
    const=$made/baselines/constant_${task}_${jac}.json
    [ -f "$const" ] || $py -m dualarm_gym.baselines $env_id \
      --env-kwargs "$(diag_kwargs $jac | $py -c "import json, sys; print(json.dumps({**json.load(sys.stdin), 'split': 'train'}))")" \
      --seeds 0-5 --budget 400000 --objective force_rmse --out "$const"
    cp "$dest/baselines/oracle_${task}_${jac}_$diag.json" "$made/baselines/"
  done
done
rm -f "$made"/baselines/*.state
$py -m dualarm_gym.heldout --diagnostic $diag --dir "$made" --out results/heldout_${diag}_made
