#!/usr/bin/env bash
# Measures the farm's own cost and how it scales from 1 to 2 workers.
#
# 1. The quickstart sweep with the default pool: the store's share of the wall time
#    (claims, batched writes, heartbeats), as `farm run` reports it on its last line.
# 2. Four identical-length PPO jobs on the AUV task (fixed env-step budgets, so every job
#    does the same work) with --jobs 1 and --jobs 2: the throughput ratio.
#
# Usage: scripts/farm_scaling.sh [PATH_TO_FARM]   (default target/release/farm)
set -euo pipefail
farm=${1:-target/release/farm}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

echo "== quickstart, all cores"
"$farm" run experiments/quickstart.json --db "$dir/quick.sqlite" --quiet 2>&1 | tail -1

cat > "$dir/equal.json" <<'JSON'
{"name": "equal", "base": {"algorithm": "ppo", "env": {"kind": "auv"}, "budget": {"env_steps": 30000}},
 "grid": {"seed": {"range": [0, 4]}}}
JSON
for jobs in 1 2; do
  start=$(date +%s.%N)
  "$farm" run "$dir/equal.json" --db "$dir/equal-$jobs.sqlite" --jobs "$jobs" --quiet 2>&1 | tail -1
  end=$(date +%s.%N)
  python3 -c "print(f'== 4 equal PPO jobs, --jobs $jobs: {($end - $start):.2f} s wall, {4 * 30000 / ($end - $start):.0f} env steps/s')"
  echo "$end - $start" | python3 -c "import sys; a, b = sys.stdin.read().split(' - '); open('$dir/t$jobs', 'w').write(str(float(a) - float(b)))"
done
python3 -c "t1 = float(open('$dir/t1').read()); t2 = float(open('$dir/t2').read()); print(f'== speed-up from 1 to 2 workers: {t1 / t2:.2f}x')"
