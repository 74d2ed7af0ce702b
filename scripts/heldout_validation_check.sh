#!/usr/bin/env bash
# A shipped row against its fixed rows on N fresh validation episodes of the training conditions
# (split train, seeds 20008 on: past the 8 that PPO's selection and the searches chose on, and
# far from the test splits' 1000-1029 and 2000-2029), for a row whose test interval is too wide
# to say whether it is below its zero action. Writes OUT/table.md (resumable).
#   bash scripts/heldout_validation_check.sh TASK JACOBIAN OUT N ROW [ROW ...]
#   e.g. bash scripts/heldout_validation_check.sh cabinet JR_prime results/validation_cabinet_JR_prime 256 \
#          adaptive residual_score residual_score_fallback
set -euo pipefail
cd "$(dirname "$0")/.."
task=$1 jac=$2 out=$3 n=$4
shift 4
src=agents/pretrained/heldout
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/baselines"
for f in "$src"/baselines/constant_*.json; do
  case $f in *no_ft_offset*) continue ;; esac
  ln -s "$PWD/$f" "$dir/baselines/"
done
for p in "$src/${task}_${jac}"_score* "$src/${task}_${jac}"_search*.json; do
  case $p in *.metrics.json) continue ;; esac
  [ -e "$p" ] && ln -s "$PWD/$p" "$dir/"
done
.venv/bin/python -m dualarm_gym.experiments.heldout --dir "$dir" --split train --seed-start 20008 --seeds "$n" \
  --tasks "$task" --jacobians "$jac" --rows "$@" --out "$out"
