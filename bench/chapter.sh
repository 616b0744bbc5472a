#!/usr/bin/env bash
# The dissertation's whole results chapter: every study file under studies/
# (five groups, 27 files, 1,780 GA runs) through one real gaga-server on a
# fresh SQLite file, all submitted at once. Reports the total wall time, each
# study's start and end (seconds after the first submission), the seconds by
# stage summed over all child jobs (their stage timings; a child runs one
# thread, so these are its CPU-seconds plus any time the machine took from it
# while loaded), the server's CPU-seconds (utime + stime), runs per minute, the
# server's peak RSS (VmHWM), and the sha256 of each study's table (study.csv)
# against bench/chapter_digests.txt.
#
#   bench/chapter.sh                         # the whole chapter; needs build/
#   bench/chapter.sh studies/05-*/dog.json   # only these study files
#   POINTS=1 REPEATS=2 bench/chapter.sh      # a subset: each sweep's first POINTS values, REPEATS repeats
#   RECORD=1 bench/chapter.sh                # write the digests instead of checking them
#   WORKERS=1 SERVER=... GAGA=... bench/chapter.sh   # worker count (default: the cores), other binaries
#
# A subset's digests are recorded and checked under their own keys
# (file@pPOINTSrREPEATS), so a subset run never checks against the full one.
# Exit status: 1 when a digest differs from the recorded one.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-out/chapter}
SERVER=${SERVER:-./build/server/gaga-server}
GAGA=${GAGA:-./build/client/gaga}
DIGESTS=${DIGESTS:-bench/chapter_digests.txt}
POINTS=${POINTS:-0}    # 0: every value of every sweep axis
REPEATS=${REPEATS:-0}  # 0: the file's repeats
if [ $# -gt 0 ]; then FILES=("$@"); else mapfile -t FILES < <(ls studies/*/*.json | sort); fi
rm -rf "$OUT"
mkdir -p "$OUT/specs" "$OUT/tables"

# The specs as submitted (trimmed to the subset, if any), in one interpreter.
PY=python3
[ -x /usr/bin/python3 ] && PY=/usr/bin/python3  # not a version manager's shim, slow under load
"$PY" - "$OUT/specs" "$POINTS" "$REPEATS" "${FILES[@]}" <<'EOF'
import json, os, sys
out, points, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
for path in sys.argv[4:]:
    spec = json.load(open(path))
    if points > 0:
        for axis in spec.get("sweep", []):
            for k in ("values", "labels"):
                if k in axis:
                    axis[k] = axis[k][:points]
    if repeats > 0:
        if "rom_uncertainty" in spec:  # one GA per member, no repeats
            ru = spec["rom_uncertainty"]
            ru["members"] = min(ru.get("members", repeats), repeats)
        else:
            spec["repeats"] = repeats
    key = path.removeprefix("studies/").removesuffix(".json").replace("/", "__")
    json.dump(spec, open(os.path.join(out, key + ".json"), "w"), indent=1)
EOF

"$SERVER" serve --db "$OUT/gaga.db" --grpc-listen 127.0.0.1:0 --http-listen 127.0.0.1:0 \
  --workers "${WORKERS:-0}" > "$OUT/server.out" 2> "$OUT/server.log" &
SERVER_PID=$!
trap 'kill -TERM "$SERVER_PID" 2> /dev/null || true; wait "$SERVER_PID" 2> /dev/null || true' EXIT
GRPC="" HTTP=""
for _ in $(seq 1 200); do
  read -r GRPC HTTP < <(awk '$1 == "listening" {print $3, $5}' "$OUT/server.out") || true
  [ -n "$GRPC" ] && break
  sleep 0.05
done
[ -n "$GRPC" ] || { echo "chapter: gaga-server did not start" >&2; cat "$OUT/server.log" >&2; exit 1; }
ADDR="127.0.0.1:$GRPC"
until "$GAGA" --server "$ADDR" health > /dev/null 2>&1; do sleep 0.05; done

: > "$OUT/ids.txt"
start_ms=$(date +%s%3N)
for s in "$OUT"/specs/*.json; do
  key=$(basename "$s" .json)
  id=$("$GAGA" --server "$ADDR" submit "$s" | awk 'NR == 1 {print $1}')
  echo "$key $id" >> "$OUT/ids.txt"
done
echo "chapter: ${#FILES[@]} studies submitted (POINTS=$POINTS REPEATS=$REPEATS), server pid $SERVER_PID"

# Waits for every study, then gathers the children's stage timings.
"$PY" - "$HTTP" "$OUT/ids.txt" "$start_ms" "$SERVER_PID" "$OUT/report.json" <<'EOF'
import json, os, sys, time, urllib.request
http, ids_file, start_ms, pid, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], sys.argv[5]
base = f"http://127.0.0.1:{http}/v1/jobs/"
studies = [line.split() for line in open(ids_file) if line.strip()]
def get(i):
    try:
        with urllib.request.urlopen(base + i) as r:
            return json.load(r)
    except urllib.error.HTTPError as e:
        if e.code == 404:
            return None
        raise
def f(j, snake, camel, d=0):
    return j.get(snake, j.get(camel, d))
ended = {"SUCCEEDED", "FAILED", "CANCELLED"}
last = 0
while True:
    jobs = {k: get(i) for k, i in studies}
    open_ = [k for k, j in jobs.items() if j["state"] not in ended]
    if not open_:
        break
    if time.time() - last > 60:
        last = time.time()
        print(f"chapter: {(time.time() * 1000 - start_ms) / 1000:.0f} s: {len(studies) - len(open_)} of "
              f"{len(studies)} studies done", flush=True)
    time.sleep(1)
end_ms = max(int(f(j, "end_time_ms", "endTimeMs")) for j in jobs.values())
status = open(f"/proc/{pid}/status").read()
hwm_kb = int(next(l.split()[1] for l in status.splitlines() if l.startswith("VmHWM:")))
stat = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
tick = os.sysconf("SC_CLK_TCK")
server_cpu = (int(stat[11]) + int(stat[12])) / tick  # utime, stime
stages, cached, runs, failed, per_study = {}, {}, 0, 0, []
for k, i in studies:
    j = jobs[k]
    n = 0
    study_stages = {}
    while True:
        c = get(f"{i}-{n:05d}")
        if c is None:
            break
        n += 1
        runs += 1
        failed += c["state"] != "SUCCEEDED"
        for t in c.get("stages", []):
            name = t.get("stage", "?")
            if t.get("cached"):
                cached[name] = cached.get(name, 0) + 1
            else:
                sec = float(t.get("seconds", 0))
                stages[name] = stages.get(name, 0) + sec
                study_stages[name] = study_stages.get(name, 0) + sec
    per_study.append({"study": k, "id": i, "state": j["state"], "children": n,
                      "start_s": (int(f(j, "start_time_ms", "startTimeMs")) - start_ms) / 1000,
                      "end_s": (int(f(j, "end_time_ms", "endTimeMs")) - start_ms) / 1000,
                      "stage_seconds": study_stages})
wall = (end_ms - start_ms) / 1000
report = {"wall_s": wall, "runs": runs, "failed_runs": failed, "runs_per_min": runs / (wall / 60),
          "stage_seconds": stages, "cached_stages": cached, "server_cpu_s": server_cpu,
          "peak_rss_mib": hwm_kb / 1024, "studies": per_study}
json.dump(report, open(out, "w"), indent=1)
for s in per_study:
    top = ", ".join(f"{n} {v:.0f}" for n, v in sorted(s["stage_seconds"].items(), key=lambda x: -x[1])[:3])
    print(f"chapter: {s['study']:<48} {s['state']:<9} {s['children']:>4} runs  start {s['start_s']:7.1f} s  "
          f"end {s['end_s']:7.1f} s  ({top})")
print("chapter: stage seconds over all children: " +
      ", ".join(f"{n} {v:.1f}" for n, v in sorted(stages.items(), key=lambda x: -x[1])) +
      "  (cached: " + ", ".join(f"{n} {v}" for n, v in sorted(cached.items())) + ")")
print(f"chapter: server CPU {server_cpu:.1f} s, peak RSS {hwm_kb / 1024:.0f} MiB (VmHWM)")
print(f"chapter: {runs} runs ({failed} not succeeded) in {wall:.1f} s: {runs / (wall / 60):.1f} runs/min")
EOF

# The tables and their digests.
suffix=""
if [ "$POINTS" != 0 ] || [ "$REPEATS" != 0 ]; then suffix="@p${POINTS}r${REPEATS}"; fi
: > "$OUT/digests.txt"
while read -r key id; do
  "$GAGA" --server "$ADDR" study table "$id" > "$OUT/tables/$key.csv" 2> /dev/null || true
  echo "$(sha256sum < "$OUT/tables/$key.csv" | awk '{print $1}') $key$suffix" >> "$OUT/digests.txt"
done < "$OUT/ids.txt"
if [ "${RECORD:-0}" = 1 ]; then
  touch "$DIGESTS"
  keys=$(awk '{print $2}' "$OUT/digests.txt")
  { grep -v -F -w -f <(echo "$keys") "$DIGESTS" || true; cat "$OUT/digests.txt"; } | sort -k2 > "$DIGESTS.new"
  mv "$DIGESTS.new" "$DIGESTS"
  echo "chapter: recorded $(wc -l < "$OUT/digests.txt") digests in $DIGESTS"
  exit 0
fi
bad=0
while read -r digest key; do
  want=$(awk -v k="$key" '$2 == k {print $1}' "$DIGESTS" 2> /dev/null || true)
  if [ -z "$want" ]; then
    echo "chapter: $key: no recorded digest"
  elif [ "$want" != "$digest" ]; then
    echo "chapter: $key: study.csv DIFFERS from the recorded digest"
    bad=1
  fi
done < "$OUT/digests.txt"
[ "$bad" = 0 ] && echo "chapter: every study.csv matches its recorded digest"
exit "$bad"
