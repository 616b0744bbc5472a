#!/usr/bin/env bash
# Status-poll throughput over REST while a job runs (not part of ctest).
#
# Starts gaga-server on a fresh SQLite file on free loopback ports, submits a
# long job (the Tyrannosaurus with a 4-million-generation GA, about two
# minutes of one core), and while it runs drives wrk for DURATION against
# GET /v1/jobs/{id} and then, in the same run and under the same load, against
# GET /healthz (the baseline: no job lookup, no JSON encoding of a job). Prints
# requests/s and p99 latency of both and their ratio, checks the job was
# running throughout, then cancels it and stops the server.
#
#   bench/poll_bench.sh                 # 30 s each, 1 wrk thread, 16 connections
#   DURATION=10s CONNECTIONS=32 bench/poll_bench.sh
set -euo pipefail
cd "$(dirname "$0")/.."
DURATION=${DURATION:-30s}
CONNECTIONS=${CONNECTIONS:-16}
THREADS=${THREADS:-1}
command -v wrk > /dev/null || { echo "poll_bench: wrk is missing (apt-get install wrk; scripts/setup does)" >&2; exit 2; }
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release > /dev/null
cmake --build build -j"${JOBS:-2}" --target gaga-server gaga > /dev/null
SERVER=./build/server/gaga-server
GAGA=./build/client/gaga
WORK=$(mktemp -d)
"$SERVER" serve --db "$WORK/gaga.db" --grpc-listen 127.0.0.1:0 --http-listen 127.0.0.1:0 \
  --workers 1 --threads-per-job 1 --http-threads 2 --drain-seconds 0 > "$WORK/server.out" 2> "$WORK/server.log" &
SERVER_PID=$!
cleanup() {
  kill -TERM "$SERVER_PID" 2> /dev/null || true
  wait "$SERVER_PID" 2> /dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT
for _ in $(seq 1 200); do
  grep -q '^listening' "$WORK/server.out" 2> /dev/null && break
  sleep 0.05
done
GRPC=127.0.0.1:$(awk '$1 == "listening" {print $3}' "$WORK/server.out")
HTTP=127.0.0.1:$(awk '$1 == "listening" {print $5}' "$WORK/server.out")
cat > "$WORK/long.json" <<'JSON'
{"model": "tyrannosaurus", "ga": {"population": 1000, "iterations": 4000000}}
JSON
JOB_ID=$("$GAGA" --server "$GRPC" submit "$WORK/long.json" | awk '{print $1}')
state() { "$GAGA" --server "$GRPC" get "$JOB_ID" | awk '{print $2; exit}'; }
stage() { "$GAGA" --server "$GRPC" get "$JOB_ID" | awk '{print $NF; exit}'; }
for _ in $(seq 1 600); do
  [ "$(stage)" = find_path ] && break
  sleep 0.1
done
[ "$(stage)" = find_path ] || { echo "poll_bench: the job did not reach the GA" >&2; exit 1; }

run_wrk() {  # URL -> "requests/s p99"
  wrk -t"$THREADS" -c"$CONNECTIONS" -d"$DURATION" --latency "$1" > "$WORK/wrk.txt"
  local rps p99 errors
  rps=$(awk '/^Requests\/sec:/ {print $2}' "$WORK/wrk.txt")
  p99=$(awk '$1 == "99%" {print $2}' "$WORK/wrk.txt")
  errors=$(awk '/Non-2xx or 3xx responses:/ {print $5}' "$WORK/wrk.txt")
  if [ -n "$errors" ]; then echo "poll_bench: $errors non-2xx responses from $1" >&2; exit 1; fi
  echo "$rps $p99"
}
echo "poll_bench: job $JOB_ID running (GA); wrk $THREADS thread(s), $CONNECTIONS connections, $DURATION per URL"
read -r JOB_RPS JOB_P99 < <(run_wrk "http://$HTTP/v1/jobs/$JOB_ID")
[ "$(state)" = RUNNING ] || { echo "poll_bench: the job stopped running during the poll run" >&2; exit 1; }
read -r HEALTH_RPS HEALTH_P99 < <(run_wrk "http://$HTTP/healthz")
[ "$(state)" = RUNNING ] || { echo "poll_bench: the job stopped running during the baseline run" >&2; exit 1; }
"$GAGA" --server "$GRPC" cancel "$JOB_ID" > /dev/null
printf '%-22s %12s %10s\n' "route" "requests/s" "p99"
printf '%-22s %12s %10s\n' "GET /v1/jobs/{id}" "$JOB_RPS" "$JOB_P99"
printf '%-22s %12s %10s\n' "GET /healthz (baseline)" "$HEALTH_RPS" "$HEALTH_P99"
awk -v a="$JOB_RPS" -v b="$HEALTH_RPS" 'BEGIN {printf "job polls run at %.2f of the baseline rate\n", a / b}'
