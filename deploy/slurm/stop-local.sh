#!/usr/bin/env bash
# Stops the one-node cluster started by start-local.sh: slurmd, slurmctld and
# munged, each by the pid in its pid file (nothing else is signalled).
# Idempotent: a daemon that is not running is skipped. Exit 77 when Slurm is
# not installed (tests skip), else 0.
set -euo pipefail
STATE="${GAGA_SLURM_DIR:-/var/tmp/gaga-slurm}"
if ! command -v sinfo >/dev/null 2>&1; then
  echo "stop-local: slurm not installed; nothing to stop" >&2
  exit 77
fi
stop() {  # stop NAME PIDFILE
  local pid
  [ -s "$2" ] || return 0
  pid="$(cat "$2")"
  if kill -0 "$pid" 2>/dev/null; then
    kill -TERM "$pid"
    for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then kill -KILL "$pid"; fi
    echo "stop-local: stopped $1 ($pid)"
  fi
  rm -f "$2"
}
stop slurmd "$STATE/slurmd.pid"
stop slurmctld "$STATE/slurmctld.pid"
stop munged /run/munge/munged.pid
