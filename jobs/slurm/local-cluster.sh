#!/usr/bin/env bash
# A real single-node Slurm on this machine, for trying and testing jobs/slurm/ without a cluster.
#
#   jobs/slurm/local-cluster.sh install   apt-get install slurmctld slurmd munge (Debian/Ubuntu, as root)
#   jobs/slurm/local-cluster.sh up        configure (if not yet) and start munged, slurmctld and slurmd; wait idle
#   jobs/slurm/local-cluster.sh down      stop them (scontrol shutdown, then munged) and forget old jobs
#   jobs/slurm/local-cluster.sh status    sinfo
#
# It needs root, and no systemd: the daemons are started by hand, as ../shared/docs/schedulers.md describes.
# /etc/slurm/slurm.conf is written only when absent or written by this script before (its first line says so);
# a slurm.conf of your own is never touched, and `up` then refuses.
set -euo pipefail

conf=/etc/slurm/slurm.conf
marker="# written by raystream jobs/slurm/local-cluster.sh"

need_root() {
  if [ "$(id -u)" != 0 ]; then
    echo "local-cluster.sh: $1 needs root (it installs packages, writes $conf and starts daemons)" >&2
    exit 1
  fi
}

install() {
  need_root install
  if command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null; then
    echo "slurm and munge are installed"
    return
  fi
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurmctld slurmd munge >/dev/null
  echo "installed: $(slurmctld -V)"
}

write_conf() {
  if [ -e "$conf" ] && [ "$(head -n1 "$conf")" != "$marker" ]; then
    echo "local-cluster.sh: $conf exists and is not ours; not touching it (move it away to use this script)" >&2
    exit 1
  fi
  local host mem
  host=$(hostname -s)
  # RealMemory may not exceed the real memory; half of it leaves room for everything else.
  mem=$(awk '/MemTotal/ { print int($2 / 1024 / 2) }' /proc/meminfo)
  mkdir -p /etc/slurm /var/lib/slurm/slurmctld /var/lib/slurm/slurmd /var/log/slurm
  # CR_Core: without it each job claims the node's memory and array tasks run one at a time.
  # proctrack/linuxproc and task/none keep Slurm away from cgroups, which containers rarely let it use.
  cat >"$conf" <<EOF
$marker
ClusterName=local
SlurmctldHost=$host
NodeName=$host CPUs=$(nproc) RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
MinJobAge=600
StateSaveLocation=/var/lib/slurm/slurmctld
SlurmdSpoolDir=/var/lib/slurm/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
EOF
}

running() { [ -e "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

up() {
  need_root up
  for tool in munged slurmctld slurmd sinfo; do
    command -v "$tool" >/dev/null || { echo "local-cluster.sh: $tool is missing; run: $0 install" >&2; exit 1; }
  done
  write_conf
  mkdir -p /run/munge && chown munge:munge /run/munge
  running /run/munge/munged.pid || runuser -u munge -- /usr/sbin/munged
  munge -n | unmunge | grep -q 'STATUS:.*Success' || { echo "local-cluster.sh: munge does not work" >&2; exit 1; }
  running /run/slurmctld.pid || slurmctld
  running /run/slurmd.pid || slurmd
  for _ in $(seq 60); do
    if sinfo -h -o %t 2>/dev/null | grep -qx idle; then
      sinfo
      return
    fi
    sleep 1
  done
  echo "local-cluster.sh: the node did not become idle in 60 s; see /var/log/slurm/" >&2
  sinfo >&2 || true
  exit 1
}

down() {
  need_root down
  if running /run/slurmctld.pid || running /run/slurmd.pid; then
    scontrol shutdown >/dev/null 2>&1 || true
    for _ in $(seq 30); do
      running /run/slurmctld.pid || running /run/slurmd.pid || break
      sleep 1
    done
  fi
  if running /run/munge/munged.pid; then
    kill "$(cat /run/munge/munged.pid)"
  fi
  # A clean slate for the next `up`: job ids start again at 1 and no old job comes back.
  rm -rf /var/lib/slurm/slurmctld/*
  echo "slurm and munge stopped"
}

case "${1:-}" in
  install) install ;;
  up) up ;;
  down) down ;;
  status) sinfo ;;
  *)
    echo "usage: $0 install|up|down|status" >&2
    exit 2
    ;;
esac
