#!/usr/bin/env bash
# Starts a one-node Slurm on this machine, as root and without systemd (docs/DESIGN.md §6), for
# the tests and for trying `farm slurm` locally. Installs Debian's slurm-wlm, munge and
# slurm-client when absent. Everything it writes lives in $FARM_SLURM_STATE (default
# /tmp/farm-slurm): the config, spool, logs and the PIDs that scripts/slurm-down.sh stops.
# Clients find the config through SLURM_CONF; this script prints the line to export.
set -euo pipefail
state="${FARM_SLURM_STATE:-/tmp/farm-slurm}"

if [[ $(id -u) -ne 0 ]]; then
    echo "slurm-up.sh: must run as root (it starts munged, slurmctld and slurmd)" >&2
    exit 1
fi
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
    || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
    echo "slurm-up.sh: installing slurm-wlm munge slurm-client" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        slurm-wlm munge slurm-client >/dev/null
fi

mkdir -p "$state/ctld" "$state/spool"
conf="$state/slurm.conf"
cat >"$conf" <<CONF
ClusterName=farm
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
MpiDefault=none
ReturnToService=2
StateSaveLocation=$state/ctld
SlurmdSpoolDir=$state/spool
SlurmctldPidFile=$state/slurmctld.pid
SlurmdPidFile=$state/slurmd.pid
SlurmctldLogFile=$state/slurmctld.log
SlurmdLogFile=$state/slurmd.log
NodeName=localhost CPUs=$(nproc) State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$conf"

# munge: a key, its run directory, and the daemon as user munge (unless one runs).
if [[ ! -s /etc/munge/munge.key ]]; then
    runuser -u munge -- mungekey --create
fi
mkdir -p /run/munge /var/log/munge /var/lib/munge
chown munge:munge /run/munge /var/log/munge /var/lib/munge
if ! pgrep -x munged >/dev/null; then
    runuser -u munge -- /usr/sbin/munged
    for _ in $(seq 50); do [[ -s /run/munge/munged.pid ]] && break; sleep 0.1; done
    cp /run/munge/munged.pid "$state/munged.pid"
fi

if [[ -s "$state/slurmctld.pid" ]] && kill -0 "$(cat "$state/slurmctld.pid")" 2>/dev/null; then
    echo "slurm-up.sh: already running (state in $state)" >&2
else
    rm -f "$state/slurmctld.pid" "$state/slurmd.pid"
    slurmctld -f "$conf"
    slurmd -f "$conf"
fi

# Ready when the node is idle.
for _ in $(seq 100); do
    if sinfo -h -o '%t' 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
        echo "slurm-up.sh: one-node Slurm is up; export SLURM_CONF=$conf" >&2
        exit 0
    fi
    sleep 0.2
done
echo "slurm-up.sh: the node did not come up; see $state/slurmctld.log and $state/slurmd.log" >&2
sinfo >&2 || true
exit 1
