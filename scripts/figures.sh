#!/usr/bin/env bash
# Every committed figure, redrawn from the committed stores (nothing is trained): the
# paper's experiments and their ten- and twenty-seed extensions, the paper-faithful
# reading's, Fig. 3 as the paper lays it out for both, and the HTML report. Run by
# scripts/reproduce.sh after its sweeps; on its own after a change to the drawing.
#
#   scripts/figures.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
farm=./target/release/farm
db=${FARM_PAPER_DB:-results/paper.sqlite}
faithful_db=${FARM_PAPER_FAITHFUL_DB:-results/paper_faithful.sqlite}
twenty_db=${FARM_TWENTY_SEEDS_DB:-results/paper_twenty_seeds.sqlite}
group_by=variant,algorithm,appo.arms,env.difficulty
for sweep in paper_comparison ablation_arms generalization paper_comparison_ten_seeds; do
    "$farm" plot --db "$db" --sweep "$sweep" --out results/figures --group-by "$group_by"
done
if [[ -f $twenty_db ]]; then
    "$farm" plot --db "$twenty_db" --sweep paper_comparison_twenty_seeds --out results/figures \
        --group-by "$group_by"
fi
# The paper's Fig. 3 layout: (a) algorithms, (b) arm counts, (c) difficulties.
"$farm" plot --db "$db" --sweep paper_comparison --out results/figures \
    --fig3-panels paper_comparison,ablation_arms,generalization > /dev/null
"$farm" report --db "$db" --html results/report.html \
    --fig3-panels paper_comparison,ablation_arms,generalization > /dev/null
# Successive halving and Hyperband on Pendulum (docs/SEARCH.md): each search's figure.
search_db=${FARM_SEARCH_DB:-results/search_pendulum.sqlite}
if [[ -f $search_db ]]; then
    for sweep in search_pendulum_halving_s0 search_pendulum_hyperband_s0; do
        "$farm" plot --db "$search_db" --sweep "$sweep" --out results/figures > /dev/null
    done
fi
# Stores of the later parts of scripts/reproduce.sh, where they exist.
[[ -f $faithful_db ]] || { echo "wrote results/figures/ and results/report.html"; exit 0; }
for sweep in paper_faithful_comparison paper_faithful_comparison_ten_seeds; do
    "$farm" plot --db "$faithful_db" --sweep "$sweep" --out results/figures/paper_faithful \
        --group-by "$group_by"
done
"$farm" plot --db "$faithful_db" --sweep paper_faithful_comparison --out results/figures/paper_faithful \
    --fig3-panels paper_faithful_comparison,paper_faithful_ablation,paper_faithful_generalization > /dev/null
# Its report page: the comparison (every figure) with the paper's Fig. 3 panels; the
# whole store's page would be 7.6 MB, most of it per-update bandit strips.
"$farm" report --db "$faithful_db" --sweep paper_faithful_comparison --html results/report_paper_faithful.html \
    --fig3-panels paper_faithful_comparison,paper_faithful_ablation,paper_faithful_generalization > /dev/null
echo "wrote results/figures/, results/report.html and results/report_paper_faithful.html"
