#!/usr/bin/env bash
# The paper's three experiments (Table 1 scale, five seeds; APPO and PPO with ten, where
# C1 final needed them) into results/paper.sqlite (or $FARM_PAPER_DB), then the
# statistics tables of the whole store; then the other readings of the paper
# (experiments/reading_*.json) into results/readings.sqlite (or $FARM_READINGS_DB), the paper-faithful reading
# (experiments/paper_faithful_*.json) into results/paper_faithful.sqlite (or
# $FARM_PAPER_FAITHFUL_DB), and their paired comparisons (results/readings_tables.md);
# held-out evaluations for C3 (results/held_out.sqlite) and twenty seeds of the first
# reading's C1 (results/paper_twenty_seeds.sqlite); the paper-faithful reading with
# target_kl (results/paper_faithful_fixes.sqlite); the tuned reading's searches and
# winners (results/tuned.sqlite) and the Pendulum search check (results/search_pendulum.sqlite);
# last, every figure and the HTML
# report (scripts/figures.sh) and the verdicts table of results/REPRODUCTION.md (farm
# verdicts). FARM_SKIP_READINGS=1 stops after the first part.
# Rerun the same command after any interruption: finished jobs are kept, running ones
# continue from their checkpoints (results/checkpoints/). Extra arguments go to every
# `farm run` (e.g. --jobs 4).
#
#   scripts/reproduce.sh [farm run options]
set -euo pipefail
cd "$(dirname "$0")/.."
# FARM_PAPER_DB: another store for the paper's experiments.
db=${FARM_PAPER_DB:-results/paper.sqlite}
sweeps=(paper_comparison ablation_arms generalization paper_comparison_ten_seeds)
cargo build --release --quiet
farm=./target/release/farm
for sweep in "${sweeps[@]}"; do
    "$farm" run "experiments/$sweep.json" --db "$db" "$@"
done
"$farm" report --db "$db" --stats --bandit > results/reproduction_tables.md
{
    echo
    echo "## Paired comparisons (farm compare)"
    echo
    echo "paper_comparison, every group against PPO, early and final windows:"
    echo
    "$farm" compare --db "$db" --sweep paper_comparison --baseline PPO \
        --window 0-149 --window 150-299 --window 450-549 --window last100
    echo
    echo "paper_comparison_ten_seeds, APPO against PPO with ten seeds:"
    echo
    "$farm" compare --db "$db" --sweep paper_comparison_ten_seeds \
        --window 0-149 --window 450-549 --window last100
    echo
    echo "paper_comparison, every group against APPO (C4: the return variance too):"
    echo
    "$farm" compare --db "$db" --sweep paper_comparison --baseline APPO \
        --window 0-149 --window 450-549 --window last100 --variance
    echo
    echo "ablation_arms, every pair of arm sets:"
    echo
    "$farm" compare --db "$db" --sweep ablation_arms --window 0-199 --window 450-549 --window last100
    echo
    echo "generalization, difficulties in training and on held-out layouts:"
    echo
    "$farm" compare --db "$db" --sweep generalization --window last100 --held-out 1000
} >> results/reproduction_tables.md
echo "wrote results/reproduction_tables.md"
if [[ ${FARM_SKIP_READINGS:-} == 1 ]]; then
    scripts/figures.sh
    exit 0
fi

readings_db=${FARM_READINGS_DB:-results/readings.sqlite}
readings=(reading_targets reading_targets_ten_seeds reading_episode_updates
    reading_no_target_kl reading_bandit_bonus reading_obstacles)
for sweep in "${readings[@]}"; do
    "$farm" run "experiments/$sweep.json" --db "$readings_db" "$@"
done
# Ten-seed extensions of readings `farm verdicts` cannot decide with five (it decides
# nothing below ten pairs), in a store of their own (readings.sqlite is at 90 MB), seeded
# with the five-seed sweep's jobs so that seeds 0-4 are not run again.
ten_db=${FARM_READINGS_TEN_DB:-results/readings_ten_seeds.sqlite}
for sweep in reading_episode_updates reading_bandit_bonus; do
    "$farm" merge --into "$ten_db" --sweep "$sweep" "$readings_db"
    "$farm" run "experiments/${sweep}_ten_seeds.json" --db "$ten_db" "$@"
done
# The paper-faithful reading (two targets, an update per episode, SAC: the largest
# sweeps) in a store of its own, so that no committed store passes ~100 MB. Its
# comparison shares the generalisation's easy APPO and PPO jobs, the ten-seed comparison
# the ten-seed ablation's 9-arm ones.
faithful_db=${FARM_PAPER_FAITHFUL_DB:-results/paper_faithful.sqlite}
for sweep in paper_faithful_ablation paper_faithful_generalization paper_faithful_comparison \
    paper_faithful_ablation_ten_seeds paper_faithful_comparison_ten_seeds; do
    "$farm" run "experiments/$sweep.json" --db "$faithful_db" "$@"
done
scripts/readings_tables.sh "$faithful_db" "$readings_db" > results/readings_tables.md
echo "wrote results/readings_tables.md"

# C3 from stored held-out evaluations: the three generalisation sweeps (the first
# reading's with PPO beside APPO: ten PPO jobs to run, the other twenty are the first
# store's) in a store of their own, every done job's final policy evaluated on 100
# episodes of layouts from its seed + 1000, which no run trained on.
held_db=${FARM_HELD_OUT_DB:-results/held_out.sqlite}
"$farm" merge --into "$held_db" --sweep generalization "$db"
"$farm" merge --into "$held_db" --sweep reading_obstacles "$readings_db"
"$farm" merge --into "$held_db" --sweep paper_faithful_generalization "$faithful_db"
"$farm" run experiments/generalization_ppo.json --db "$held_db" "$@"
for sweep in generalization_ppo reading_obstacles paper_faithful_generalization; do
    "$farm" eval --db "$held_db" --sweep "$sweep" --held-out 1000 --store > /dev/null
done
# Twenty seeds of the first reading's APPO and PPO, where ten left C1 undecided.
twenty_db=${FARM_TWENTY_SEEDS_DB:-results/paper_twenty_seeds.sqlite}
"$farm" merge --into "$twenty_db" --sweep paper_comparison_ten_seeds "$db"
"$farm" run experiments/paper_comparison_twenty_seeds.json --db "$twenty_db" "$@"
# The paper-faithful reading with PPO's target_kl back on (issue 35), in a store of its own.
fixes_db=${FARM_PAPER_FAITHFUL_FIXES_DB:-results/paper_faithful_fixes.sqlite}
"$farm" run experiments/paper_faithful_target_kl.json --db "$fixes_db" "$@"
"$farm" run experiments/paper_faithful_target_kl_ten_seeds.json --db "$fixes_db" "$@"
# The tuned reading (issue 36): one search per learner on the tuning seed, then the
# winners on seeds 0-9 beside the defaults (the first store's ten-seed jobs, merged).
tuned_db=${FARM_TUNED_DB:-results/tuned.sqlite}
for search in tuned_ppo_search tuned_appo_search; do
    "$farm" run "experiments/$search.json" --db "$tuned_db" "$@"
done
"$farm" merge --into "$tuned_db" --sweep paper_comparison_ten_seeds "$db"
"$farm" run experiments/tuned_comparison.json --db "$tuned_db" "$@"
# SAC's search, in a store of its own (about ten times a PPO search), and its winner on
# seeds 0-9 beside the tuned reading's other groups and SAC at its defaults (seeds 0-4 are
# the first store's), one sweep in one more store.
"$farm" run experiments/tuned_sac_search.json --db "${FARM_TUNED_SAC_DB:-results/tuned_sac.sqlite}" "$@"
tuned_sac_cmp_db=${FARM_TUNED_SAC_COMPARISON_DB:-results/tuned_sac_comparison.sqlite}
"$farm" merge --into "$tuned_sac_cmp_db" --sweep tuned_comparison "$tuned_db"
"$farm" merge --into "$tuned_sac_cmp_db" --sweep paper_comparison "$db"
"$farm" run experiments/tuned_sac_comparison.json --db "$tuned_sac_cmp_db" "$@"
# PBT over epsilon, one population per seed, against APPO and PPO (issue 36).
for seed in 0 1 2 3 4 5 6 7 8 9; do
    "$farm" run "experiments/pbt_eps/pbt_eps_s$seed.json" --db "${FARM_PBT_EPS_DB:-results/pbt_eps.sqlite}" "$@"
done
# Its controls: the same 8 first members run straight (equal compute), and each winner's
# epsilon schedule replayed on seed + 10 (the manifests come from
# scripts/pbt_eps_replay_manifests.py, which reads the PBT store).
for seed in 0 1 2 3 4 5 6 7 8 9; do
    "$farm" run "experiments/pbt_eps/pbt_eps_straight_s$seed.json" --db "${FARM_PBT_EPS_STRAIGHT_DB:-results/pbt_eps_straight.sqlite}" "$@"
    "$farm" run "experiments/pbt_eps/pbt_eps_replay_s$seed.json" --db "${FARM_PBT_EPS_REPLAY_DB:-results/pbt_eps_replay.sqlite}" "$@"
done
scripts/pbt_eps_table.py --pbt "${FARM_PBT_EPS_DB:-results/pbt_eps.sqlite}" --paper "$db" \
    --straight "${FARM_PBT_EPS_STRAIGHT_DB:-results/pbt_eps_straight.sqlite}" \
    --replay "${FARM_PBT_EPS_REPLAY_DB:-results/pbt_eps_replay.sqlite}" --twenty "$twenty_db"
# Successive halving and Hyperband against the full grid on Pendulum, and PBT against its
# own first members run straight (docs/SEARCH.md).
scripts/search_vs_grid.py --db "${FARM_SEARCH_DB:-results/search_pendulum.sqlite}"
scripts/pbt_vs_straight.py --db "${FARM_SEARCH_PBT_DB:-results/search_pbt_pendulum.sqlite}"
# The same comparison on the synthetic learner, whose optimum is known (seconds).
scripts/search_vs_grid.py --family synthetic --db "${FARM_SEARCH_SYNTHETIC_DB:-results/search_synthetic.sqlite}"

# Every figure and the HTML report, from the stores above.
scripts/figures.sh

# The reading × claim verdicts, decided by `farm verdicts`' one rule from the stores above
# (the claims file names them by their default paths).
"$farm" verdicts experiments/claims/paper.json --update results/REPRODUCTION.md
