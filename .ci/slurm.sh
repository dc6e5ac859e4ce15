#!/usr/bin/env bash
# A single-node Slurm cluster on this machine (loopback only), for the test that submits a
# sharded sweep as a job array. `.ci/slurm.sh up DIR` installs and starts munged, slurmctld and
# slurmd with their state, spool, pid and log files under DIR; `.ci/slurm.sh down DIR` stops
# them by their pid files. A daemon that does not come up fails the script with its log.
set -euo pipefail
cmd=$1
dir=$2

if [ "$cmd" = down ]; then
    for pid in "$dir"/slurmd.pid "$dir"/slurmctld.pid; do
        [ -f "$pid" ] && kill "$(cat "$pid")" 2>/dev/null || true
    done
    [ -f /run/munge/munged.pid ] && kill "$(cat /run/munge/munged.pid)" 2>/dev/null || true
    exit 0
fi

export DEBIAN_FRONTEND=noninteractive
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    apt-get update -qq
    apt-get install -y -qq slurm-wlm munge >/dev/null
fi
mkdir -p "$dir"/state "$dir"/spool
host=$(hostname -s)
cpus=$(nproc)
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))
cat > "$dir"/slurm.conf <<CONF
ClusterName=ffsweep-ci
SlurmctldHost=$host
SlurmUser=root
SlurmctldPort=6817
SlurmdPort=6818
AuthType=auth/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=ci Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$dir"/slurm.conf

# munge: a key, its run folder, the daemon as the munge user.
if [ ! -s /etc/munge/munge.key ]; then
    dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null
    chown munge:munge /etc/munge/munge.key
    chmod 400 /etc/munge/munge.key
fi
mkdir -p /run/munge /var/log/munge /var/lib/munge
chown munge:munge /run/munge /var/log/munge /var/lib/munge
if ! munge -n >/dev/null 2>&1; then
    su -s /bin/sh munge -c munged || { echo "munged did not start:"; cat /var/log/munge/munged.log 2>/dev/null; exit 1; }
fi
for _ in $(seq 50); do munge -n >/dev/null 2>&1 && break; sleep 0.1; done
munge -n >/dev/null || { echo "munged does not answer:"; cat /var/log/munge/munged.log 2>/dev/null; exit 1; }

slurmctld -f "$SLURM_CONF" || { echo "slurmctld did not start:"; cat "$dir"/slurmctld.log; exit 1; }
slurmd -f "$SLURM_CONF" || { echo "slurmd did not start:"; cat "$dir"/slurmd.log; exit 1; }
for _ in $(seq 100); do
    sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)' && break
    sleep 0.2
done
if ! sinfo -h -o %t | grep -qE '^(idle|mix|alloc)'; then
    echo "the Slurm node did not come up:"; sinfo; cat "$dir"/slurmctld.log "$dir"/slurmd.log; exit 1
fi
sinfo
