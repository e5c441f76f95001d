#!/usr/bin/env bash
# How long `farm run` takes to stop after SIGTERM: the time from the signal to exit 130,
# with every running job checkpointed. A job stops at its next resumable point (PPO and
# APPO between two updates, SAC between two episodes), so the latency is at most one
# rollout + update (+ APPO's evaluations) or one SAC episode, plus writing the checkpoint.
# Slurm's `--signal=B:TERM@T` lead time must cover it (docs/CLUSTER.md).
#
#   scripts/stop_latency.sh [REPEATS]    # FARM_SIMD=scalar, NAMES="sac_default" to choose
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-3}
farm=${FARM:-target/release/farm}
[[ -x $farm ]] || cargo build --release --quiet
work=$(mktemp -d /tmp/farm-stop-latency.XXXXXX)
trap 'rm -rf "$work"' EXIT

# The paper-faithful APPO (an update after every episode, five evaluation episodes after
# it), the AUV defaults' PPO (2048-step rollouts) and SAC (an update per step).
declare -A configs=(
    [appo_paper_faithful]='{"algorithm": "appo", "env": {"kind": "auv", "world": {"targets": 2}}, "budget": {"episodes": 1000}, "ppo": {"rollout": "episode", "target_kl": null}, "appo": {"arms": "arms9", "eval_episodes": 5}}'
    [ppo_default]='{"algorithm": "ppo", "env": {"kind": "auv"}, "budget": {"episodes": 1000}}'
    [sac_default]='{"algorithm": "sac", "env": {"kind": "auv"}, "budget": {"episodes": 1000}}'
)
echo "| job | SIMD | stop latencies (s) |"
echo "|---|---|---|"
for name in ${NAMES:-appo_paper_faithful ppo_default sac_default}; do
    latencies=()
    for r in $(seq "$repeats"); do
        db="$work/$name-$r.sqlite"
        echo "{\"name\": \"$name\", \"base\": ${configs[$name]}, \"grid\": {\"seed\": [$r]}}" > "$work/$name.json"
        "$farm" run "$work/$name.json" --db "$db" --jobs 1 --quiet --checkpoint-every 1h 2>/dev/null &
        pid=$!
        # Signal at a random moment once the job has stored a few episodes and then run
        # DELAY more seconds (default 30: SAC's first 5000 steps are random actions
        # without gradient steps; it learns at every step after them).
        until [[ -f $db ]] && [[ $(python3 -c "import sqlite3,sys; print(sqlite3.connect(sys.argv[1]).execute('select count(*) from episodes').fetchone()[0])" "$db" 2>/dev/null || echo 0) -ge 3 ]]; do
            sleep 0.5
        done
        sleep "${DELAY:-30}.$((RANDOM % 10))"
        start=$(date +%s.%N)
        kill -TERM "$pid"
        wait "$pid" || true
        latencies+=("$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$start" "$(date +%s.%N)")")
    done
    echo "| $name | ${FARM_SIMD:-default} | ${latencies[*]} |"
done
