#!/usr/bin/env bash
# Runs each libFuzzer target of a -DGAGA_FUZZ=ON build for a bounded time.
#   tests/fuzz/run_fuzzers.sh <build dir> [seconds per target] [target ...]
# Defaults: 45 s, every target. Each starts from its seeds (generated, hand
# written) and regressions plus the corpus it grew in earlier runs
# (<build>/tests/fuzz/corpus/<target>, kept); a crasher is written to
# <build>/tests/fuzz/artifacts/<target>/ (emptied at the start), printed in
# base64, and the script exits 1 after the
# other targets ran. Limits per input: 2 GiB RSS, 1 GiB per allocation, 20 s.
# GAGA_FUZZ_SKIP_CHECKS (tests/fuzz/fuzz_util.h) turns named checks off.
set -uo pipefail
build="${1:?usage: run_fuzzers.sh <build dir> [seconds] [target ...]}"
seconds="${2:-45}"
shift $(( $# >= 2 ? 2 : 1 ))
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(job_spec study model http spool_blob)
src="$(cd "$(dirname "$0")" && pwd)"
fuzz_dir="$build/tests/fuzz"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1}"
# The targets' temporary SQLite files and spools: in memory when there is one.
[ -z "${TMPDIR:-}" ] && [ -d /dev/shm ] && [ -w /dev/shm ] && export TMPDIR=/dev/shm

declare -A dict=([job_spec]=job_spec [study]=job_spec [model]=model [http]=http)
declare -A max_len=([job_spec]=4096 [study]=4096 [model]=16384 [http]=16384 [spool_blob]=4096)
failed=()
for t in "${targets[@]}"; do
  bin="$fuzz_dir/fuzz_$t"
  [ -x "$bin" ] || { echo "run_fuzzers: $bin is missing (configure with -DGAGA_FUZZ=ON)"; exit 2; }
  corpus="$fuzz_dir/corpus/$t" artifacts="$fuzz_dir/artifacts/$t"
  rm -rf "$artifacts"
  mkdir -p "$corpus" "$artifacts"
  dirs=("$corpus" "$fuzz_dir/seeds/$t" "$src/regressions/$t")
  [ -d "$src/seeds/$t" ] && dirs+=("$src/seeds/$t")
  opts=(-max_total_time="$seconds" -rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=20
        -max_len="${max_len[$t]}" -artifact_prefix="$artifacts/" -print_final_stats=1)
  [ -n "${dict[$t]:-}" ] && opts+=(-dict="$src/dicts/${dict[$t]}.dict")
  start=$SECONDS
  "$bin" "${opts[@]}" "${dirs[@]}" > "$fuzz_dir/fuzz_$t.log" 2>&1
  rc=$?
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$fuzz_dir/fuzz_$t.log" | grep -o '[0-9]*$')
  echo "fuzz_$t: ${runs:-?} inputs in $((SECONDS - start)) s, corpus $(ls "$corpus" | wc -l) files, exit $rc"
  if [ $rc -ne 0 ]; then
    failed+=("$t")
    grep -E 'ERROR|gaga-fuzz|SUMMARY|Test unit written|==[0-9]+==' "$fuzz_dir/fuzz_$t.log" | head -30
    echo "  (full log: $fuzz_dir/fuzz_$t.log)"
    # The crasher itself, so a CI log is enough to add it to regressions/.
    for f in "$artifacts"/*; do
      [ -f "$f" ] && [ "$(stat -c %s "$f")" -le 65536 ] || continue
      echo "  $f (base64):"
      base64 -w 100 "$f" | sed 's/^/    /'
    done
  fi
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "run_fuzzers: crashes in ${failed[*]}; the inputs are in $fuzz_dir/artifacts/"
  exit 1
fi
