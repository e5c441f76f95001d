#!/usr/bin/env bash
# Checkpoint size and write time per algorithm on the AUV at paper scale (hidden 256,
# Table 1 episodes), measured in farm run itself: one PPO, one APPO and one SAC job on
# the easy site checkpoint every few seconds for a while, then SIGTERM writes a last
# one. Prints, from farm.log, each checkpoint's size, write time and episodes done.
#
#   scripts/checkpoint_bench.sh [SECONDS (default 120)] [INTERVAL (default 10s)]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-120}
interval=${2:-10s}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cat > "$dir/bench.json" <<'JSON'
{"name": "checkpoint_bench", "base": {"algorithm": "ppo", "env": {"kind": "auv", "difficulty": "easy"},
  "budget": {"episodes": 1000}},
 "grid": {"seed": {"range": [0, 1]}},
 "variants": [{"name": "appo", "set": {"algorithm": "appo"}}, {"name": "sac", "set": {"algorithm": "sac"}}]}
JSON
cargo build --release --quiet
./target/release/farm run "$dir/bench.json" --db "$dir/bench.sqlite" --jobs 3 --quiet \
    --checkpoint-every "$interval" 2>/dev/null &
pid=$!
sleep "$seconds"
kill -TERM "$pid"
wait "$pid" || true
./target/release/farm status --db "$dir/bench.sqlite" | sed -n 1p
python3 - "$dir/bench.sqlite" "$dir/farm.log" <<'PY'
import re, sqlite3, sys
db, log = sys.argv[1], sys.argv[2]
algorithm = dict(sqlite3.connect(db).execute("SELECT key, algorithm FROM jobs"))
print("| algorithm | checkpoints | last: episodes | last: size (MB) | write time (ms): mean | max |")
print("|---|---|---|---|---|---|")
rows = {}
for line in open(log):
    if "checkpoint written" not in line:
        continue
    fields = dict(re.findall(r"(\w+)=([^\s]+)", line))
    job = fields["job"].strip('"')
    rows.setdefault(algorithm[job], []).append(
        (int(fields["episodes"]), int(fields["bytes"]), float(fields["seconds"]),
         int(fields["env_steps"])))
for name in ("ppo", "appo", "sac"):
    points = rows.get(name, [])
    if not points:
        continue
    episodes, size, _, _ = points[-1]
    times = [1000 * p[2] for p in points]
    print(f"| {name} | {len(points)} | {episodes} | {size / 1e6:.2f} | {sum(times) / len(times):.1f} | {max(times):.1f} |")
sac = rows.get("sac", [])
if len(sac) >= 2 and sac[-1][3] > sac[0][3]:
    per_step = (sac[-1][1] - sac[0][1]) / (sac[-1][3] - sac[0][3])
    # A 1000-episode SAC run on the easy site takes 166k-201k env steps (learnability).
    at = sac[0][1] + per_step * (200_000 - sac[0][3])
    print(f"SAC: {per_step:.0f} bytes per stored transition; at 200,000 transitions "
          f"(a 1000-episode easy run) about {at / 1e6:.0f} MB")
PY
