#!/usr/bin/env bash
# A local single-node Slurm cluster for brainsad's tests (and for trying the Slurm backend on
# one machine). Idempotent: `start` installs what is missing (Debian's slurmctld, slurmd,
# slurm-client and munge, as root with apt), writes /etc/slurm/slurm.conf when there is none,
# starts the daemons that are not running, and waits for the node to be idle; run again, it
# does nothing. `stop` stops only the daemons this script started (their pids are recorded in
# /run/brainsad-slurm/started). `status` prints the node's state.
#
# The cluster: one node (this host, every core, 90% of the memory), one partition `debug`, no
# accounting (no slurmdbd: sacct does not work, squeue does), no cgroups, KillWait 5 s.
# Facts and traps: docs/slurm.md ("The local test cluster").
set -euo pipefail

STATE=/run/brainsad-slurm
CONF=/etc/slurm/slurm.conf
MARK="# written by brainsad scripts/slurm-local.sh"
PACKAGES=(slurmctld slurmd slurm-client munge)

die() { echo "slurm-local: $*" >&2; exit 1; }

alive() { # process $1 exists, is named $2 and is not a zombie (a container's pid 1 may never reap)
  local stat
  stat=$(cat "/proc/$1/stat" 2>/dev/null) || return 1
  [[ "$(cat "/proc/$1/comm" 2>/dev/null)" == "$2" ]] && [[ "${stat##*) }" != Z* ]]
}

running() { # a daemon named $1 is running (by its pid file $2, else by name)
  [[ -f "$2" ]] && alive "$(cat "$2")" "$1" && return 0
  local pid
  for pid in $(pgrep -x "$1" 2>/dev/null); do alive "$pid" "$1" && return 0; done
  return 1
}

install_packages() {
  local missing=()
  for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [[ ${#missing[@]} -eq 0 ]] && return 0
  [[ $(id -u) -eq 0 ]] || die "installing ${missing[*]} needs root (run as root, or install them yourself)"
  command -v apt-get >/dev/null || die "no apt-get: install ${missing[*]} with your package manager"
  echo "slurm-local: installing ${missing[*]} with apt-get" >&2
  # Post-install scripts cannot start services without systemd ("policy-rc.d denied"): harmless.
  DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
}

write_conf() {
  if [[ -f $CONF ]]; then
    grep -qF "$MARK" "$CONF" || die "$CONF exists and was not written by this script: not touching a real cluster's configuration"
    return 0
  fi
  local host cpus mem
  host=$(hostname -s)
  cpus=$(nproc)
  mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 9 / 10 ))
  install -d /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
  cat > "$CONF" <<CONF
$MARK
ClusterName=brainsad-local
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
ReturnToService=2
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
# Without it every job is given the whole node's memory and array tasks run one at a time.
DefMemPerCPU=$(( mem / cpus ))
KillWait=5
SchedulerType=sched/builtin
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
}

record() { install -d "$STATE"; echo "$1" >> "$STATE/started"; }

start() {
  install_packages
  write_conf
  if ! running munged /run/munge/munged.pid; then
    [[ -s /etc/munge/munge.key ]] || die "no /etc/munge/munge.key (reinstall munge)"
    # munged refuses to run as root ("Logfile is insecure"): as the munge user.
    install -d -o munge -g munge /run/munge
    runuser -u munge -- /usr/sbin/munged
    record munged:/run/munge/munged.pid
  fi
  if ! running slurmctld /run/slurmctld.pid; then
    /usr/sbin/slurmctld
    record slurmctld:/run/slurmctld.pid
  fi
  if ! running slurmd /run/slurmd.pid; then
    /usr/sbin/slurmd
    record slurmd:/run/slurmd.pid
  fi
  local state="" deadline=$((SECONDS + 20))
  while (( SECONDS < deadline )); do
    # sinfo waits long for a controller that is not up: bounded.
    state=$(timeout 3 sinfo -h -N -o %T 2>/dev/null | head -1 || true)
    case "$state" in idle|mixed|allocated|completing) echo "slurm-local: node $(hostname -s) $state"; return 0;; esac
    sleep 0.2
  done
  die "the node is not up after 20 s (state '${state:-no answer}'); see /var/log/slurm/"
}

stop() {
  [[ -f $STATE/started ]] || { echo "slurm-local: nothing started by this script"; return 0; }
  # Reverse order: slurmd, slurmctld, munged.
  tac "$STATE/started" | while IFS=: read -r name pidfile; do
    if [[ -f $pidfile ]] && pid=$(cat "$pidfile") && alive "$pid" "$name"; then
      kill "$pid"
      for _ in $(seq 1 50); do alive "$pid" "$name" || break; sleep 0.2; done
      echo "slurm-local: stopped $name ($pid)"
    fi
  done
  rm -f "$STATE/started"
}

case "${1:-start}" in
  start) start ;;
  stop) stop ;;
  status) sinfo -N 2>/dev/null || echo "slurm-local: no cluster answering" ;;
  *) die "usage: $0 [start|stop|status]" ;;
esac
