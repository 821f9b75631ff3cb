#!/usr/bin/env bash
# A single-node Slurm on this machine, for tests and trying `sweep-gpu slurm` out:
#
#   scripts/slurm-local.sh up       # munge key, slurm.conf from `hostname` and `nproc`, munged,
#                                   # slurmctld, slurmd; checked with sinfo and `srun -N1 hostname`
#   scripts/slurm-local.sh status   # the daemons this script started, sinfo, squeue
#   scripts/slurm-local.sh down     # cancels this cluster's jobs, stops what `up` started
#
# Needs root and Debian's packages (`apt-get install -y --no-install-recommends slurm-wlm munge`);
# no systemd. Everything but the munge key lives in $SLURM_LOCAL_DIR (default
# /tmp/sweep-gpu-slurm): slurm.conf, state, spool, logs and the daemons' pid files. Clients find
# the cluster with `export SLURM_CONF=$SLURM_LOCAL_DIR/slurm.conf` (printed by `up`). `down`
# stops only the processes whose pids `up` recorded (munged only if `up` started it), never by
# name, and removes the directory (SLURM_LOCAL_KEEP=1 keeps it, logs included).
# Ports: SLURM_LOCAL_PORT (slurmctld, default 6817) and the next one (slurmd).
# GPUs: SLURM_LOCAL_GPUS=N (default 0) declares N GPUs on the node (gres/gpu, AutoDetect off),
# backed by stand-in device files in $SLURM_LOCAL_DIR, so that Slurm allocates GPU numbers and
# sets SLURM_JOB_GPUS as on a GPU node; the jobs then run on whatever adapter wgpu sees.
set -euo pipefail

DIR=${SLURM_LOCAL_DIR:-/tmp/sweep-gpu-slurm}
CONF=$DIR/slurm.conf
PORT=${SLURM_LOCAL_PORT:-6817}
GPUS=${SLURM_LOCAL_GPUS:-0}
export SLURM_CONF=$CONF

say() { echo "slurm-local: $*" >&2; }
die() { say "$*"; exit "${2:-1}"; }

# The pid recorded in $1 if that process is alive and is the program $2 (not a reused pid).
live_pid() {
  local f=$1 name=$2 pid
  [ -s "$f" ] || return 1
  pid=$(tr -dc '0-9' <"$f")
  [ -n "$pid" ] && [ -r "/proc/$pid/comm" ] && [ "$(cat "/proc/$pid/comm")" = "$name" ] && echo "$pid"
}

# Stops the process recorded in $1 (program $2): SIGTERM, then SIGKILL after 10 s.
stop_pid() {
  local pid
  pid=$(live_pid "$1" "$2") || return 0
  kill -TERM "$pid" 2>/dev/null || true
  for _ in $(seq 100); do
    [ -e "/proc/$pid" ] || { say "stopped $2 (pid $pid)"; return 0; }
    sleep 0.1
  done
  kill -KILL "$pid" 2>/dev/null || true
  say "killed $2 (pid $pid) after 10 s"
}

need() {
  [ "$(id -u)" -eq 0 ] || die "must run as root (munged and slurmd need it)" 3
  local missing=()
  for c in munged munge unmunge slurmctld slurmd sinfo srun sbatch squeue scancel; do
    command -v "$c" >/dev/null || missing+=("$c")
  done
  [ ${#missing[@]} -eq 0 ] ||
    die "missing ${missing[*]}: apt-get install -y --no-install-recommends slurm-wlm munge" 3
}

munge_up() {
  install -d -o munge -g munge -m 0700 /etc/munge /var/lib/munge /var/log/munge
  install -d -o munge -g munge -m 0755 /run/munge
  if [ ! -s /etc/munge/munge.key ]; then
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    say "made /etc/munge/munge.key"
  fi
  chown munge:munge /etc/munge/munge.key
  chmod 0400 /etc/munge/munge.key
  if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    say "munged already runs; using it"
    return
  fi
  munged --force 2>>"$DIR/log/munged.err" || die "munged did not start: $(tail -3 "$DIR/log/munged.err")"
  for _ in $(seq 50); do
    if [ -s /run/munge/munged.pid ] && munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
      cp /run/munge/munged.pid "$DIR/munged.pid"
      say "started munged (pid $(cat "$DIR/munged.pid"))"
      return
    fi
    sleep 0.1
  done
  die "munged started but \`munge -n | unmunge\` fails"
}

write_conf() {
  local host cpus gres=""
  host=$(hostname)
  cpus=$(nproc)
  if [ "$GPUS" -gt 0 ]; then
    gres=" Gres=gpu:$GPUS"
    echo "AutoDetect=off" >"$DIR/gres.conf"
    for k in $(seq 0 $((GPUS - 1))); do
      # A character device like /dev/null: Slurm needs one file per GPU, nothing opens it.
      [ -e "$DIR/gpu$k" ] || mknod "$DIR/gpu$k" c 1 3
      echo "Name=gpu File=$DIR/gpu$k" >>"$DIR/gres.conf"
    done
  fi
  cat >"$CONF" <<EOF
# Written by scripts/slurm-local.sh: one node, $host, $cpus CPUs.
ClusterName=sweepgpu
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
SchedulerType=sched/backfill
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MinJobAge=600
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
$( [ "$GPUS" -gt 0 ] && echo "GresTypes=gpu" )
NodeName=$host CPUs=$cpus State=UNKNOWN$gres
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

up() {
  need
  if pid=$(live_pid "$DIR/slurmctld.pid" slurmctld); then
    say "already up (slurmctld pid $pid); SLURM_CONF=$CONF"
    echo "SLURM_CONF=$CONF"
    return
  fi
  mkdir -p "$DIR/state" "$DIR/spool" "$DIR/log"
  munge_up
  write_conf
  slurmctld -f "$CONF" || die "slurmctld did not start: $(tail -5 "$DIR/log/slurmctld.log" 2>/dev/null)"
  slurmd -f "$CONF" || die "slurmd did not start: $(tail -5 "$DIR/log/slurmd.log" 2>/dev/null)"
  local state=""
  for _ in $(seq 300); do
    state=$(sinfo -h -N -o %t 2>/dev/null | head -1 || true)
    [ "$state" = idle ] && break
    sleep 0.1
  done
  [ "$state" = idle ] || die "the node is not idle after 30 s (sinfo: ${state:-nothing}); logs in $DIR/log"
  local ran
  ran=$(timeout 60 srun -N1 hostname) || die "\`srun -N1 hostname\` failed; logs in $DIR/log"
  [ "$ran" = "$(hostname)" ] || die "\`srun -N1 hostname\` printed '$ran'"
  say "up: node $(hostname) idle, srun ran; slurmctld pid $(cat "$DIR/slurmctld.pid"), slurmd pid $(cat "$DIR/slurmd.pid")"
  echo "SLURM_CONF=$CONF"
}

down() {
  if [ -e "$CONF" ] && live_pid "$DIR/slurmctld.pid" slurmctld >/dev/null; then
    local jobs
    jobs=$(squeue -h -o %A 2>/dev/null | sort -u | tr '\n' ' ' || true)
    if [ -n "${jobs// /}" ]; then
      # shellcheck disable=SC2086
      scancel $jobs 2>/dev/null || true
      say "cancelled jobs $jobs"
      for _ in $(seq 100); do
        [ -z "$(squeue -h -o %A 2>/dev/null)" ] && break
        sleep 0.1
      done
    fi
  fi
  stop_pid "$DIR/slurmd.pid" slurmd
  stop_pid "$DIR/slurmctld.pid" slurmctld
  if [ -e "$DIR/munged.pid" ]; then
    stop_pid "$DIR/munged.pid" munged
  fi
  if [ "${SLURM_LOCAL_KEEP:-0}" = 1 ]; then
    rm -f "$DIR/munged.pid"
    say "down; $DIR kept"
  else
    rm -rf "$DIR"
    say "down"
  fi
}

status() {
  local any=0
  for d in slurmctld slurmd munged; do
    if pid=$(live_pid "$DIR/$d.pid" "$d"); then
      echo "$d: pid $pid"
      any=1
    fi
  done
  if [ "$any" = 0 ]; then
    echo "down (nothing of $DIR runs)"
    return 1
  fi
  echo "SLURM_CONF=$CONF"
  sinfo || true
  squeue || true
}

case "${1:-}" in
  up) up ;;
  down) down ;;
  status) status ;;
  *) die "usage: $0 up|down|status" 2 ;;
esac
