#!/usr/bin/env bash
# Study 5 of the dissertation: the ipsilateral-phase study of the
# four quadrupeds (studies/05-ipsilateral-phase/*.json: 10 phases x 10 runs
# each, 400 GA runs) through a real gaga-server on a fresh SQLite file, all
# four studies submitted at once. Prints each study's wall time, the total,
# and writes each table (CSV) and plot (SVG) to out/study5/.
#
#   bench/study5.sh              # needs build/ (scripts/test or cmake --build build)
#   WORKERS=1 bench/study5.sh    # other worker counts (default: the cores, 1 thread per job)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=out/study5
SERVER=./build/server/gaga-server
GAGA=./build/client/gaga
rm -rf "$OUT"
mkdir -p "$OUT"
"$SERVER" serve --db "$OUT/gaga.db" --grpc-listen 127.0.0.1:0 --http-listen 127.0.0.1:0 \
  --workers "${WORKERS:-0}" > "$OUT/server.out" 2> "$OUT/server.log" &
SERVER_PID=$!
trap 'kill -TERM "$SERVER_PID" 2> /dev/null || true; wait "$SERVER_PID" 2> /dev/null || true' EXIT
PORT=""
for _ in $(seq 1 200); do
  PORT=$(awk '$1 == "listening" {print $3}' "$OUT/server.out")
  [ -n "$PORT" ] && break
  sleep 0.05
done
[ -n "$PORT" ] || { echo "study5: gaga-server did not start" >&2; cat "$OUT/server.log" >&2; exit 1; }
ADDR="127.0.0.1:$PORT"
until "$GAGA" --server "$ADDR" health > /dev/null 2>&1; do sleep 0.05; done

now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
start=$(now)
declare -A ids
for f in studies/05-ipsilateral-phase/*.json; do
  m=$(basename "$f" .json)
  ids[$m]=$("$GAGA" --server "$ADDR" submit "$f" | awk 'NR == 1 {print $1}')
done
for m in "${!ids[@]}"; do
  "$GAGA" --server "$ADDR" watch "${ids[$m]}" > /dev/null 2>&1 || true
  t=$(now)
  state=$("$GAGA" --server "$ADDR" --json get "${ids[$m]}" | python3 -c 'import json,sys; print(json.load(sys.stdin)["state"])')
  "$GAGA" --server "$ADDR" study table "${ids[$m]}" > "$OUT/$m.csv" 2> /dev/null || true
  "$GAGA" --server "$ADDR" study plot "${ids[$m]}" -o "$OUT/$m.svg" 2> /dev/null || true
  printf 'study5: %-12s %-9s done after %s s (table rows: %s)\n' "$m" "$state" "$(elapsed "$start" "$t")" \
    "$(($(wc -l < "$OUT/$m.csv") - 1))"
done
end=$(now)
echo "study5: all four studies (400 GA runs) in $(elapsed "$start" "$end") s"
