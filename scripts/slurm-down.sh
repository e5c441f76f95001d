#!/usr/bin/env bash
# Stops the daemons scripts/slurm-up.sh started, by the PIDs it recorded (munged only if
# it was started by slurm-up.sh).
set -uo pipefail
state="${FARM_SLURM_STATE:-/tmp/farm-slurm}"
for daemon in slurmd slurmctld munged; do
    pidfile="$state/$daemon.pid"
    [[ -s "$pidfile" ]] || continue
    pid="$(cat "$pidfile")"
    if kill "$pid" 2>/dev/null; then
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -9 "$pid" 2>/dev/null || true
    fi
    rm -f "$pidfile"
done
