#!/usr/bin/env bash
# The best policy-search row of each case where a search is the best learned row (docs/heldout.md):
# three training seeds each (--seed 0 1 2), then the seed whose choice scored best on the common
# validation episodes is shipped (python -m dualarm_gym.experiments.select), every seed reported
# in the file's "selection" entry, then its fallback. Cabinet J'_R, whose gains have cliffs that
# its 32 validation episodes did not show (docs/heldout.md), is chosen on 256 fresh ones instead,
# by the worst tenth of each seed's paired improvement over the zero action
# (select --paired-episodes). Each search resumes from its <out>.state.
# On 2 cores, alone: about 4 min (table J'_R), 40 min (cabinet J_R) and 80 min (cabinet J'_R).
#   bash scripts/heldout_search_seeds.sh [RUNS_DIR]   (default runs/search_seeds)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/search_seeds}
dest=agents/pretrained/heldout
py=.venv/bin/python
mkdir -p "$runs"
search() {  # NAME ENV_ID KWARGS [FLAGS...]: seeds 0-2 into RUNS_DIR, the selection into DEST
  local name=$1 env_id=$2 kwargs=$3
  shift 3
  for seed in 0 1 2; do
    out=$runs/${name}_s$seed.json
    [ -f "$out" ] && continue
    (cd $dest && ../../../$py -m dualarm_gym.experiments.policy_search "$env_id" --env-kwargs "$kwargs" "$@" \
      --seed $seed --out "$OLDPWD/$out")
  done
  rm -f "$dest/$name.json" "$dest/${name}_fallback.json"
  # shellcheck disable=SC2086  # select_flags: words, or none
  $py -m dualarm_gym.experiments.select "$runs/${name}_s0.json" "$runs/${name}_s1.json" "$runs/${name}_s2.json" \
    ${select_flags:-} --out "$dest/$name.json"
  $py -m dualarm_gym.experiments.fallback "$dest/$name.json" --out "$dest/${name}_fallback.json"
}
search table_JR_prime_search DualArmTable-v0 '{"jacobian": "JR_prime", "robot": "fri_tare", "gains": "tuned"}' \
  --budget 960000
search cabinet_JR_search_constant DualArmCabinet-v0 '{"jacobian": "JR", "robot": "fri_tare", "gains": "tuned"}' \
  --budget 12000000 --episodes 32 --cvar 0.5 --sigma 0.005 --validation-episodes 32 \
  --start baselines/constant_cabinet_JR_best.json
select_flags="--paired-episodes 256" search cabinet_JR_prime_search_cvar DualArmCabinet-v0 \
  '{"jacobian": "JR_prime", "robot": "fri_tare", "gains": "adaptive"}' \
  --budget 24000000 --episodes 32 --cvar 0.5 --sigma 0.005 --validation-episodes 32
