#!/usr/bin/env bash
# A real one-node Slurm on this machine, from Debian's slurm-wlm 22.05 and
# munge (scripts/setup.sh installs them): munged, slurmctld and slurmd as
# root without systemd (proctrack/linuxproc, task/none, no accounting), all
# state, sockets and logs in DIR, on ports 6917/6918.
#   bash scripts/slurm_local.sh start [DIR]   # prints the SLURM_CONF to export
#   bash scripts/slurm_local.sh stop  [DIR]
# DIR defaults to /tmp/ds_slurm. Clients find the cluster by
# SLURM_CONF=DIR/slurm.conf.
set -euo pipefail
cmd=${1:-}
dir=${2:-${DS_SLURM_DIR:-/tmp/ds_slurm}}
conf="$dir/slurm.conf"

stop() {
  if [ -f "$conf" ]; then
    SLURM_CONF="$conf" scontrol shutdown >/dev/null 2>&1 || true
    for pid in "$dir/slurmctld.pid" "$dir/slurmd.pid"; do
      [ -f "$pid" ] && kill "$(cat "$pid")" 2>/dev/null || true
    done
  fi
  [ -S "$dir/munge/munge.socket" ] &&
    /usr/sbin/munged -s --socket="$dir/munge/munge.socket" >/dev/null 2>&1 || true
  for _ in $(seq 50); do
    pgrep -f "slurm(ctld|d) -f $conf" >/dev/null || break
    sleep 0.1
  done
}

case "$cmd" in
  start)
    [ "$(id -u)" -eq 0 ] || { echo "slurm_local: needs root (slurmd runs jobs as their user)" >&2; exit 2; }
    for exe in /usr/sbin/munged /usr/sbin/slurmctld /usr/sbin/slurmd /usr/bin/sbatch; do
      [ -x "$exe" ] || { echo "slurm_local: $exe missing (bash scripts/setup.sh installs slurm-wlm munge)" >&2; exit 2; }
    done
    stop
    mkdir -p "$dir"/{munge,state,spool,log}
    chmod 700 "$dir/munge"
    [ -f "$dir/munge/munge.key" ] ||
      { dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 2>/dev/null; chmod 600 "$dir/munge/munge.key"; }
    /usr/sbin/munged -f --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
      --pid-file="$dir/munge/munged.pid" --log-file="$dir/log/munged.log" \
      --seed-file="$dir/munge/munged.seed"
    host=$(hostname -s)
    cat >"$conf" <<CONF
ClusterName=diffustereo
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldPort=6917
SlurmdPort=6918
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 )) State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
    /usr/sbin/slurmctld -f "$conf"
    /usr/sbin/slurmd -f "$conf"
    for _ in $(seq 100); do
      SLURM_CONF="$conf" sinfo -h -o %T 2>/dev/null | grep -qx idle && { echo "$conf"; exit 0; }
      sleep 0.2
    done
    echo "slurm_local: the node did not come up (logs in $dir/log)" >&2
    exit 1
    ;;
  stop) stop ;;
  *) echo "usage: $0 start|stop [DIR]" >&2; exit 2 ;;
esac
