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

# Reading at scale (`scripts/scale.sh` with SCALE_READ set, e.g. SCALE_READ=10000): a
# sweep of that many APPO jobs registered and run by `farm run` as above, then filled by
# scripts/synthetic_store.py with 1000 episodes and 95 bandit pulls each (about 190
# updates' worth of a Table 1 run); then the readers, timed with their peak memory.
if [[ -n "${SCALE_READ:-}" ]]; then
    n=$SCALE_READ
    cat > "$dir/read-$n.json" <<JSON
{"name": "scale_read_$n", "base": {"algorithm": "appo", "env": {"kind": "pendulum"},
 "budget": {"env_steps": 1}, "ppo": {"hidden": [4], "rollout": {"steps": 1}, "num_envs": 1, "minibatch_size": 1}},
 "grid": {"ppo.learning_rate": [0.0001, 0.0002, 0.0003, 0.0004, 0.0005], "seed": {"range": [0, $((n / 5))]}}}
JSON
    db="$dir/read-$n.sqlite"
    "$farm" run "$dir/read-$n.json" --db "$db" --jobs 2 --quiet --checkpoint-every off >/dev/null 2>&1
    python3 scripts/synthetic_store.py "$db" "scale_read_$n" 1000 95
    echo
    echo "| $n jobs × 1000 episodes | wall (s) | peak RSS (MB) |"
    echo "|---|---|---|"
    measure() {
        local name=$1
        shift
        /usr/bin/time -f "%e %M" -o "$dir/time" "$@" >/dev/null 2>&1
        read -r wall rss <"$dir/time"
        echo "| \`$name\` | $wall | $((rss / 1024)) |"
    }
    measure "farm status" "$farm" status --db "$db"
    measure "farm report --stats" "$farm" report --db "$db" --stats
    measure "farm plot" "$farm" plot --db "$db" --out "$dir/figures"
    measure "farm report --stats --html" "$farm" report --db "$db" --stats --html "$dir/page.html"
    echo
    echo "HTML page: $(($(stat -c %s "$dir/page.html") / 1024)) KB"
fi
