#!/usr/bin/env bash
# Fit the fallback (agents/fallback.py: the probe, the ranges, the oscillation bound) of every
# learned row trained on the score, anew from its policy: PPO's folders (<case>_score,
# <case>_score_hold -> <case>_..._fallback/) and each search's file (<case>_search*.json ->
# <case>_search*_fallback.json). Run it after a change to the fallback, then heldout_tables.sh.
# About 8 validation episodes a row (3 min for all, on 2 cores).
#   bash scripts/heldout_fallbacks.sh [DEST]   (default agents/pretrained/heldout)
set -euo pipefail
cd "$(dirname "$0")/.."
dest=${1:-agents/pretrained/heldout}
py=.venv/bin/python
for case in table_JR table_JR_prime cabinet_JR cabinet_JR_prime; do
  for row in score score_hold; do
    src=$dest/${case}_$row
    [ -d "$src" ] || continue
    $py -m dualarm_gym.experiments.fallback "$src" --out "${src}_fallback"
  done
done
for f in "$dest"/*_search*.json; do
  case $f in *_fallback.json | *.metrics.json) continue ;; esac
  rm -f "${f%.json}_fallback.json"
  $py -m dualarm_gym.experiments.fallback "$f" --out "${f%.json}_fallback.json"
done
