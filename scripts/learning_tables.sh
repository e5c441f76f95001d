#!/usr/bin/env bash
# The tables of docs/LEARNERS.md, "Learning the AUV task", from the committed store:
# `farm report --stats` per sweep, its per-group block only (the pairwise block of 16
# groups has 240 rows; run the report yourself for it), then each run's collapse check.
#
#   scripts/learning_tables.sh [results/learning.sqlite]
set -euo pipefail
cd "$(dirname "$0")/.."
db=${1:-results/learning.sqlite}
farm=(cargo run --release --quiet --)
for sweep in ppo_auv_hypotheses ppo_auv_round3 ppo_auv_rollout ppo_auv_rollout_minibatch ppo_auv_round4 \
    learnability ppo_generalization; do
    echo "## $sweep"
    echo
    "${farm[@]}" report --db "$db" --sweep "$sweep" --stats |
        awk '/^Probability of improvement/ { exit } { print }'
    echo
    python3 scripts/collapse_check.py "$db" "$sweep"
    echo
done
