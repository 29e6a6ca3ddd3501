#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, without systemd, for trying `amorph ensemble
# slurm` and for the Slurm integration test (crates/amorph-cli/tests/slurm.rs).
#
#   scripts/slurm-local.sh up      start munged, slurmctld and slurmd; print the SLURM_CONF to export
#   scripts/slurm-local.sh down    cancel the cluster's jobs, stop the three daemons by their pids
#   scripts/slurm-local.sh status  say whether the recorded daemons run
#
# Needs root and the Debian/Ubuntu packages slurm-wlm and munge (apt-get install slurm-wlm
# munge). Tested with Debian 12 (slurm-wlm 22.05). What it sets up:
#   - munged with a key generated for this cluster (not /etc/munge/munge.key), its socket in
#     the state directory;
#   - slurmctld and slurmd started directly (foreground mode, put in the background here), as
#     root, on 127.0.0.1;
#   - ProctrackType=proctrack/linuxproc, TaskPlugin=task/none, SelectType=select/cons_tres and
#     no cgroup.conf (22.05 has no "disabled" cgroup plugin, and a container has no systemd to
#     delegate cgroups).
# Everything lives in $AMORPH_SLURM_DIR (default /tmp/amorph-slurm): slurm.conf, the munge
# key and socket, the daemons' state, logs and pid files (pids/). `up` starts from a fresh
# state directory; `down` stops exactly the processes `up` recorded, never by name.
# Ports: $AMORPH_SLURM_PORT (slurmctld, default 6817) and the next one (slurmd).
set -euo pipefail

STATE="${AMORPH_SLURM_DIR:-/tmp/amorph-slurm}"
PORT="${AMORPH_SLURM_PORT:-6817}"
CONF="$STATE/slurm.conf"
SOCKET="$STATE/munge/munge.socket.2"
PIDS="$STATE/pids"

say() { echo "slurm-local: $*" >&2; }
die() { say "$*"; exit 1; }

alive() { # alive NAME: the recorded daemon NAME runs
  local f="$PIDS/$1"
  [[ -f "$f" ]] && kill -0 "$(cat "$f")" 2>/dev/null
}

wait_for() { # wait_for SECONDS WHAT COMMAND...: retry COMMAND every 0.2 s
  local secs="$1" what="$2"; shift 2
  local tries=$((secs * 5))
  for ((i = 0; i < tries; i++)); do
    if "$@" >/dev/null 2>&1; then return 0; fi
    sleep 0.2
  done
  die "$what did not happen within $secs s (logs: $STATE/log/)"
}

stop_pid() { # stop_pid NAME: TERM the recorded pid, wait up to 15 s, then KILL
  local f="$PIDS/$1"
  [[ -f "$f" ]] || return 0
  local pid; pid="$(cat "$f")"
  if kill -0 "$pid" 2>/dev/null; then
    kill -TERM "$pid" 2>/dev/null || true
    for ((i = 0; i < 75; i++)); do
      kill -0 "$pid" 2>/dev/null || break
      sleep 0.2
    done
    if kill -0 "$pid" 2>/dev/null; then
      say "$1 (pid $pid) ignored SIGTERM for 15 s: SIGKILL"
      kill -KILL "$pid" 2>/dev/null || true
    fi
    say "stopped $1 (pid $pid)"
  fi
  rm -f "$f"
}

node_idle() {
  local s
  s="$(SLURM_CONF="$CONF" sinfo -h -n "$NODE" -o %T 2>/dev/null)" || return 1
  [[ "$s" == idle* ]]
}

up() {
  [[ "$(id -u)" == 0 ]] || die "needs root (slurmd runs jobs as their users)"
  for c in munged mungekey munge unmunge slurmctld slurmd sinfo sbatch; do
    command -v "$c" >/dev/null 2>&1 || die "$c is not installed: apt-get install -y slurm-wlm munge"
  done
  if alive munged || alive slurmctld || alive slurmd; then
    die "a cluster from $STATE is already up (pids in $PIDS); run '$0 down' first"
  fi
  NODE="$(hostname -s)"
  local cpus; cpus="$(nproc)"
  rm -rf "$STATE"
  mkdir -p "$STATE"/{munge,ctld,spool,log} "$PIDS"
  chmod 0700 "$STATE/munge"

  # munge: a fresh key for this cluster only
  mungekey --create --keyfile="$STATE/munge/munge.key" --force
  chmod 0600 "$STATE/munge/munge.key"
  munged --foreground --force \
    --key-file="$STATE/munge/munge.key" --socket="$SOCKET" \
    --pid-file="$STATE/munge/munged.pid" --seed-file="$STATE/munge/munged.seed" \
    --log-file="$STATE/log/munged.log" </dev/null >>"$STATE/log/munged.out" 2>&1 &
  echo $! >"$PIDS/munged"
  wait_for 10 "munged answering on $SOCKET" \
    bash -c "munge -n -S '$SOCKET' | unmunge -S '$SOCKET'"
  say "munged up (pid $(cat "$PIDS/munged"))"

  # the node's memory, so that jobs that ask for some (sbatch --mem) can be placed:
  # MemTotal less 1 GiB for the system, in MB
  mem_mb=$(awk '/^MemTotal:/ { m = int($2 / 1024) - 1024; print (m > 256 ? m : 256) }' /proc/meminfo)
  cat >"$CONF" <<EOF
# written by scripts/slurm-local.sh: a one-node cluster without systemd
ClusterName=amorph-local
SlurmctldHost=$NODE(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$SOCKET
CredType=cred/munge
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/spool
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
ReturnToService=2
SlurmdParameters=config_overrides
KillWait=5
MinJobAge=600
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=local Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF

  slurmctld -D -f "$CONF" </dev/null >>"$STATE/log/slurmctld.out" 2>&1 &
  echo $! >"$PIDS/slurmctld"
  wait_for 30 "slurmctld answering" env SLURM_CONF="$CONF" scontrol ping
  say "slurmctld up (pid $(cat "$PIDS/slurmctld"))"
  slurmd -D -f "$CONF" -N "$NODE" </dev/null >>"$STATE/log/slurmd.out" 2>&1 &
  echo $! >"$PIDS/slurmd"
  wait_for 60 "node $NODE idle" node_idle
  say "slurmd up (pid $(cat "$PIDS/slurmd")); node $NODE idle with $cpus CPUs and $mem_mb MB"
  echo "export SLURM_CONF=$CONF"
}

down() {
  if [[ -f "$CONF" ]] && alive slurmctld; then
    # the cluster is ours alone: cancel what is left so that no job step outlives slurmd
    local jobs
    jobs="$(SLURM_CONF="$CONF" squeue -h -o %A 2>/dev/null || true)"
    if [[ -n "$jobs" ]]; then
      say "cancelling jobs: $(echo $jobs)"
      # shellcheck disable=SC2086
      SLURM_CONF="$CONF" scancel $jobs || true
      for ((i = 0; i < 50; i++)); do
        [[ -z "$(SLURM_CONF="$CONF" squeue -h -o %A 2>/dev/null)" ]] && break
        sleep 0.2
      done
    fi
  fi
  stop_pid slurmd
  stop_pid slurmctld
  stop_pid munged
}

status() {
  local any=1
  for d in munged slurmctld slurmd; do
    if alive "$d"; then echo "$d: running (pid $(cat "$PIDS/$d"))"; any=0; else echo "$d: not running"; fi
  done
  return $any
}

case "${1:-}" in
  up) up ;;
  down) down ;;
  status) status ;;
  *) echo "usage: $0 up|down|status   (state in \$AMORPH_SLURM_DIR, default /tmp/amorph-slurm)" >&2; exit 2 ;;
esac
