#!/usr/bin/env bash
# Everything behind the held-out comparison (docs/heldout.md), from nothing: the twelve PPO runs,
# the four best constant residuals, the four per-condition oracles, the same searches and twelve
# more PPO runs on each case's best analytic row, then the evaluation and the model cards; then
# the diagnostic no_ft_offset (the same episodes with no F/T bias and no
# tool-mass error): its oracles, the shipped rows scored on it, and everything made again on its
# own training conditions, then four of them with a force-only reward. Each step skips what is
# done, so a rerun resumes. On 2 cores: about 2 h for the first rows and 1.5 h for those on the best
# analytic row (two jobs at a time); the diagnostic took
# about 1 h more with two of its jobs at a time (this script runs them one after another).
#   bash scripts/heldout_pipeline.sh [RUNS_DIR]     (default runs/heldout)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/heldout}
dest=agents/pretrained/heldout
diag=no_ft_offset
py=.venv/bin/python
conditions() {  # [DIAGNOSTIC]: the "conditions" env kwarg, as JSON
  $py -c "import json, sys; from dualarm_gym.experiments.heldout import diagnostic_conditions as d
print(json.dumps(d(sys.argv[1]) if len(sys.argv) > 1 else 'all'))" "$@"
}
episodes() {  # JACOBIAN SPLIT CONDITIONS: the episodes' env kwargs (those of train/hyperparams/heldout.yml, the reward aside)
  $py -c "import json, sys; from dualarm_gym.experiments.heldout import HELDOUT_ENV as e
print(json.dumps({**e, 'jacobian': sys.argv[1], 'split': sys.argv[2], 'conditions': json.loads(sys.argv[3])}))" "$@"
}
env_id() { [ "$1" = table ] && echo DualArmTable-v0 || echo DualArmCabinet-v0; }

policy() {  # RUNS DEST CONDITIONS TASK JACOBIAN MODE [REWARD_WEIGHTS [HYPERPARAMS]]: one PPO run, copied to DEST
  local runs=$1 dest=$2 cond=$3 task=$4 jac=$5 mode=$6 reward=${7:+, \"reward_weights\": $7}
  local hyper=${8:-train/hyperparams/heldout.yml}
  local name=${task}_${jac}$([ "$mode" = gains ] && echo "" || echo "_$mode")
  if [ ! -f "$runs/$name/model.zip" ]; then
    rm -rf "${runs:?}/$name"
    .venv/bin/dualarm-train "$(env_id $task)" --hyperparams "$hyper" --jacobian $jac \
      --env-kwargs "{\"action_mode\": \"$mode\", \"conditions\": $cond$reward}" --seed 0 --run-dir "$runs/$name" \
      --no-progress
  fi
  mkdir -p "$dest/$name"
  cp "$runs/$name"/{model.zip,vecnormalize.pkl,agent.json,config.json} "$dest/$name/"
}

make_rows() {  # RUNS DEST CONDITIONS: the twelve PPO runs and the four best constant residuals
  local runs=$1 dest=$2 cond=$3
  mkdir -p "$runs" "$dest/baselines"
  for task in table cabinet; do
    for jac in JR JR_prime; do
      for mode in gains impedance delta_pose; do
        policy "$runs" "$dest" "$cond" $task $jac $mode
      done
      const=$dest/baselines/constant_${task}_${jac}.json
      [ -f "$const" ] || $py -m dualarm_gym.experiments.baselines "$(env_id $task)" --env-kwargs "$(episodes $jac train "$cond")" \
        --seeds 0-5 --budget 400000 --objective force_rmse --out "$const"
    done
  done
  rm -f "$dest"/baselines/*.state
}

oracles() {  # CONDITIONS SUFFIX: the per-condition oracles on the held-out episodes of CONDITIONS
  for task in table cabinet; do
    for jac in JR JR_prime; do
      $py -m dualarm_gym.experiments.baselines "$(env_id $task)" --env-kwargs "$(episodes $jac heldout "$1")" --oracle \
        --seeds 1000-1029 --budget 30000 --start "$dest/baselines/constant_${task}_${jac}.json" \
        --out "$dest/baselines/oracle_${task}_${jac}$2.json"
    done
  done
}

make_rows "$runs" "$dest" "$(conditions)"
oracles "$(conditions)" ""
# the strongest fixed controllers (the tared and adaptive rows, picked on the training conditions),
# the constant and the oracle on top of them, and the learned rows on them
bash scripts/heldout_best_analytic.sh "$dest"
bash scripts/heldout_best_learned.sh "$runs/best"
$py -m dualarm_gym.experiments.heldout --cards --video     # results/heldout/table.md, the model cards, the videos
# the diagnostic: its oracles, then the shipped rows on its episodes
oracles "$(conditions $diag)" "_$diag"
$py -m dualarm_gym.experiments.heldout --diagnostic $diag  # results/heldout_no_ft_offset/table.md
# ... and everything made again on its training conditions (the same PPO, searches and budgets;
# the oracle is the one above): does learning find the room there?
make_rows "$runs/$diag" "$dest/$diag" "$(conditions $diag)"
cp "$dest"/baselines/oracle_*_$diag.json "$dest/$diag/baselines/"
$py -m dualarm_gym.experiments.heldout --diagnostic $diag --dir "$dest/$diag" --out results/heldout_${diag}_made
$py -m dualarm_gym.experiments.heldout --diagnostic $diag --dir "$dest/$diag" --split train --out results/heldout_${diag}_made_train
# ... and with the reward on force alone (motion weight 0), J_R, gains and delta pose: is it the
# reward's trade of force for motion?
fo=$dest/${diag}_force_only
for task in table cabinet; do
  for mode in gains delta_pose; do
    policy "$runs/${diag}_force_only" "$fo" "$(conditions $diag)" $task JR $mode '{"force": 50.0, "motion": 0.0, "action": 0.01}'
  done
  mkdir -p "$fo/baselines"
  cp "$dest/$diag/baselines/constant_${task}_JR.json" "$dest/baselines/oracle_${task}_JR_$diag.json" "$fo/baselines/"
done
$py -m dualarm_gym.experiments.heldout --diagnostic $diag --dir "$fo" --out results/heldout_${diag}_force_only
$py -m dualarm_gym.experiments.heldout --diagnostic $diag --dir "$fo" --split train --out results/heldout_${diag}_force_only_train
# ... and the table's two of them with a tenth of the exploration noise (heldout_low_noise.yml)
lo=$dest/${diag}_low_noise
for mode in gains delta_pose; do
  policy "$runs/${diag}_low_noise" "$lo" "$(conditions $diag)" table JR $mode '{"force": 50.0, "motion": 0.0, "action": 0.01}' \
    train/hyperparams/heldout_low_noise.yml
done
mkdir -p "$lo/baselines"
cp "$dest/$diag/baselines/constant_table_JR.json" "$dest/baselines/oracle_table_JR_$diag.json" "$lo/baselines/"
$py -m dualarm_gym.experiments.heldout --diagnostic $diag --dir "$lo" --tasks table --out results/heldout_${diag}_low_noise
$py -m dualarm_gym.experiments.heldout --diagnostic $diag --dir "$lo" --tasks table --split train --out results/heldout_${diag}_low_noise_train
# The rows trained on the score (docs/heldout.md): residual PPO (3 seeds, the selection), its
# fallback, the policy search; each split's oracle; both tables; the rows' cards from both
bash scripts/heldout_score.sh
HYPER=score_hold.yml SUFFIX=_score_hold bash scripts/heldout_score.sh  # the slower residual PPO
bash scripts/heldout_search.sh "$dest"
bash scripts/heldout_search_seeds.sh  # a case's best search on seeds 0-2 and the choice
bash scripts/heldout_fallbacks.sh "$dest"  # every row's fallback, the searches' too
bash scripts/heldout_splits.sh "$dest"
bash scripts/heldout_tables.sh results
$py -m dualarm_gym.experiments.score_cards results/heldout/report.json results/heldout_indist/report.json
