#!/usr/bin/env bash
# Checks deploy/systemd/gaga-server.service: `systemd-analyze verify` must pass
# with no warning at all, on a copy whose ExecStart points at the built
# gaga-server (verify needs the binary to exist), and the unit must keep its
# hardening and its command line. Exit 77 (skip) without systemd-analyze.
#   systemd_verify.sh UNIT GAGA_SERVER_BIN
set -euo pipefail
UNIT="$1"
BIN="$2"
if ! command -v systemd-analyze >/dev/null 2>&1; then
  echo "systemd-analyze not installed (apt-get install systemd); skipping"
  exit 77
fi
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
grep -q '^ExecStart=/usr/local/bin/gaga-server serve ' "$UNIT" || { echo "FAIL: ExecStart is not /usr/local/bin/gaga-server serve ..."; exit 1; }
sed "s|^ExecStart=/usr/local/bin/gaga-server |ExecStart=$BIN |" "$UNIT" > "$TMP/gaga-server.service"
out="$(systemd-analyze verify --man=no "$TMP/gaga-server.service" 2>&1)" || { echo "FAIL: systemd-analyze verify:"; echo "$out"; exit 1; }
if [ -n "$out" ]; then
  echo "FAIL: systemd-analyze verify warned:"
  echo "$out"
  exit 1
fi
fail=0
need() {  # need REGEX WHAT
  if ! grep -Eq "$1" "$UNIT"; then echo "FAIL: missing $2 ($1)"; fail=1; fi
}
need '^(DynamicUser=yes|User=[a-z_][a-z0-9_-]*)$' 'a dedicated or dynamic user'
need '^StateDirectory=gaga$' 'StateDirectory for /var/lib/gaga'
need '^ProtectSystem=strict$' 'ProtectSystem=strict'
need '^NoNewPrivileges=yes$' 'NoNewPrivileges'
need '^PrivateTmp=yes$' 'PrivateTmp'
need '^Restart=on-failure$' 'restart on failure'
need '^KillSignal=SIGTERM$' 'SIGTERM for the graceful drain'
need '^TimeoutStopSec=[0-9]+s?$' 'a stop timeout'
need '^ExecStart=.* --config /etc/gaga/gaga-server.toml --db /var/lib/gaga/gaga.db$' 'the config and database paths'
[ "$fail" -eq 0 ] || exit 1
echo "ok: systemd-analyze verify passes and the unit keeps its hardening"
