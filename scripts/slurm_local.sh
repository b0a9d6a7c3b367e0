#!/usr/bin/env bash
# A one-node Slurm cluster on this host, for `make test-slurm`: installs slurm-wlm and munge
# where missing, writes a minimal slurm.conf (this host as the only node of one partition,
# process tracking through /proc, no cgroups), starts munged, slurmctld and slurmd, and waits
# until `sinfo` shows the node idle. Idempotent: a cluster that is already up is left as it is.
# Needs root. Not for a real cluster: jobs run as root, nothing is accounted.
# `scripts/slurm_local.sh stop` stops the daemons again.
set -euo pipefail

CONF=/etc/slurm/slurm.conf
MARK="# written by decalbench scripts/slurm_local.sh"
WAIT_S=${SLURM_LOCAL_WAIT_S:-90}
LOG=/var/log/slurm

say() { echo "slurm_local: $*"; }
die() { echo "slurm_local: error: $*" >&2; exit 1; }

[ "$(id -u)" = 0 ] || die "needs root (it installs packages and starts daemons)"

if [ "${1:-}" = stop ]; then  # the daemons this script started, by their pid files
    for f in /run/slurmd.pid /run/slurmctld.pid /run/munge/munged.pid; do
        [ -f "$f" ] && kill "$(cat "$f")" 2>/dev/null && say "stopped $(basename "$f" .pid)"
    done
    exit 0
fi

node_state() { sinfo -h -N -o %T 2>/dev/null | head -1 || true; }

if [ -f "$CONF" ] && grep -qF "$MARK" "$CONF" && [ "$(node_state)" = idle ]; then
    say "already up: $(sinfo -h -N -o '%N %T %c CPUs')"
    exit 0
fi

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    say "installing slurm-wlm and munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y slurm-wlm munge >/dev/null 2>&1 || { apt-get update -q >/dev/null; apt-get install -y slurm-wlm munge >/dev/null; }
fi

if [ -f "$CONF" ] && ! grep -qF "$MARK" "$CONF"; then
    die "$CONF exists and was not written by this script: this host has a Slurm of its own; not touching it"
fi

HOST=$(hostname -s)
# slurmd -C: this node's CPUs, sockets, cores and memory as slurmd sees them (its first line)
NODE=$(slurmd -C | head -1)
case "$NODE" in NodeName=*) ;; *) die "slurmd -C printed no node line: $NODE" ;; esac
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd "$LOG"
cat > "$CONF" <<EOF
$MARK
ClusterName=decalbench
SlurmctldHost=$HOST
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=$LOG/slurmctld.log
SlurmdLogFile=$LOG/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
SlurmdTimeout=60
$NODE State=UNKNOWN
PartitionName=local Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF

# munge: the key the package generated, the daemon as its own user
[ -s /etc/munge/munge.key ] || { mungekey --create 2>/dev/null || /usr/sbin/create-munge-key -f; }
chown munge:munge /etc/munge/munge.key && chmod 600 /etc/munge/munge.key
mkdir -p /run/munge /var/log/munge /var/lib/munge
chown munge:munge /run/munge /var/log/munge /var/lib/munge
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    say "starting munged"
    runuser -u munge -- /usr/sbin/munged || die "munged did not start (see /var/log/munge/munged.log)"
    for _ in $(seq 20); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.5; done
    munge -n | unmunge >/dev/null || die "munge credentials do not round-trip (see /var/log/munge/munged.log)"
fi

start() {  # name, daemon command: started unless its pid file names a live process
    local pidf=/run/$1.pid
    if [ -f "$pidf" ] && kill -0 "$(cat "$pidf")" 2>/dev/null; then
        say "$1 running (pid $(cat "$pidf")): reconfiguring"
        scontrol reconfigure >/dev/null 2>&1 || true
        return
    fi
    say "starting $1"
    "$2" || die "$1 did not start (see $LOG/$1.log)"
}
start slurmctld /usr/sbin/slurmctld
for _ in $(seq 40); do scontrol ping 2>/dev/null | grep -q UP && break; sleep 0.5; done
start slurmd /usr/sbin/slurmd

for _ in $(seq $((WAIT_S * 2))); do
    st=$(node_state)
    case "$st" in
        idle) say "up: $(sinfo -h -N -o '%N %T %c CPUs %m MB'), partition $(sinfo -h -o %P)"; exit 0 ;;
        down*|drain*) scontrol update nodename="$HOST" state=resume >/dev/null 2>&1 || true ;;
    esac
    sleep 0.5
done
echo "slurm_local: error: node $HOST not idle after ${WAIT_S} s (state: ${st:-none}); last log lines:" >&2
tail -n 5 "$LOG/slurmctld.log" "$LOG/slurmd.log" >&2 || true
exit 1
