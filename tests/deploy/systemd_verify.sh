#!/usr/bin/env bash
# Checks deploy/systemd/: `systemd-analyze verify` must pass with no warning at
# all on gaga-server.service and the backup service and timer, on copies whose
# /usr/local/bin/gaga-server points at the built binary (verify needs it to
# exist), and the server unit must keep its hardening and its command line.
# Exit 77 (skip) without systemd-analyze.
#   systemd_verify.sh UNIT GAGA_SERVER_BIN   (UNIT: deploy/systemd/gaga-server.service)
set -euo pipefail
UNIT="$(realpath "$1")"
BIN="$(realpath "$2")"
if ! command -v systemd-analyze >/dev/null 2>&1; then
  echo "systemd-analyze not installed (apt-get install systemd); skipping"
  exit 77
fi
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
grep -q '^ExecStart=/usr/local/bin/gaga-server serve ' "$UNIT" || { echo "FAIL: ExecStart is not /usr/local/bin/gaga-server serve ..."; exit 1; }
DIR="$(dirname "$UNIT")"
for u in "$UNIT" "$DIR/gaga-backup.service" "$DIR/gaga-backup.timer"; do
  sed "s|/usr/local/bin/gaga-server |$BIN |" "$u" > "$TMP/$(basename "$u")"
done
cd "$TMP"
out="$(systemd-analyze verify --man=no gaga-server.service gaga-backup.service gaga-backup.timer 2>&1)" || {
  echo "FAIL: systemd-analyze verify:"; echo "$out"; exit 1; }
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
