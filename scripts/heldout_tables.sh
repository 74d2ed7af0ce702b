#!/usr/bin/env bash
# The two tables of docs/heldout.md: the fixed rows, each split's oracle and the rows trained on
# the score, on both test splits (the earlier learned rows are docs/heldout_earlier.md's; the
# default `dualarm-eval --heldout` scores every shipped row, those too). Resumable.
#   bash scripts/heldout_tables.sh [OUT_ROOT]    (default results)
set -euo pipefail
cd "$(dirname "$0")/.."
root=${1:-results}
src=agents/pretrained/heldout
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/baselines"
for f in "$src"/baselines/constant_*.json "$src"/baselines/oracle_*.json; do
  case $f in *no_ft_offset*) continue ;; esac
  ln -s "$PWD/$f" "$dir/baselines/"
done
# every row trained on the score: PPO's folders and each search's file (not its metrics)
for p in "$src"/*_score "$src"/*_score_fallback "$src"/*_score_hold "$src"/*_score_hold_fallback \
  "$src"/*_search*.json; do
  case $p in *.metrics.json) continue ;; esac
  [ -e "$p" ] && ln -s "$PWD/$p" "$dir/"
done
py=.venv/bin/python
$py -m dualarm_gym.experiments.heldout --dir "$dir" --out "$root/heldout"
$py -m dualarm_gym.experiments.heldout --dir "$dir" --split indist --seed-start 2000 --out "$root/heldout_indist"
