#!/usr/bin/env bash
# How the farm's own costs grow with the sweep: `plan`, and `run` of N jobs so small that
# training is negligible (Pendulum, one env step, a 4-unit network), so the wall time is
# registration, claims, writes and the pool. Prints, per N: plan time, run wall time, the
# store's share of it (as `farm run` reports it) and the store time per job.
#
#   scripts/scale.sh [N ...]        (default: 1000 10000)
set -euo pipefail
cd "$(dirname "$0")/.."
sizes=("$@")
[ ${#sizes[@]} -eq 0 ] && sizes=(1000 10000)
cargo build --release --quiet
farm=$PWD/target/release/farm
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
echo "| jobs | plan (s) | run wall (s) | store (s) | store per job (ms) |"
echo "|---|---|---|---|---|"
for n in "${sizes[@]}"; do
    cat > "$dir/scale-$n.json" <<JSON
{"name": "scale_$n", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
 "budget": {"env_steps": 1}, "ppo": {"hidden": [4], "rollout": {"steps": 1}, "num_envs": 1, "minibatch_size": 1}},
 "grid": {"seed": {"range": [0, $n]}}}
JSON
    start=$(date +%s.%N)
    "$farm" plan "$dir/scale-$n.json" > /dev/null
    middle=$(date +%s.%N)
    line=$("$farm" run "$dir/scale-$n.json" --db "$dir/scale-$n.sqlite" --jobs 2 --quiet \
        --checkpoint-every off 2>&1 | tail -1)
    end=$(date +%s.%N)
    store=$(echo "$line" | sed -E 's/.*store ([0-9.]+) s.*/\1/')
    python3 -c "n, s, m, e, st = $n, $start, $middle, $end, $store
print(f'| {n} | {m - s:.2f} | {e - m:.1f} | {st:.1f} | {1000 * st / n:.2f} |')"
done
