# Shared set-up of the side-by-side scripts, sourced as
#   source "$(dirname "$0")/common.sh"; bench_init "$@"
# bench_init takes [BUILD_DIR] [SIZES...] from the arguments and sets build,
# sizes (empty when none were given), bin, repeats (REPEATS, default 3),
# prefix (BENCH_PREFIX split into words, e.g. "chrt -f 10" so that other
# processes on a shared 2-core machine do not preempt the timed run), a
# work folder removed on exit, and results (a JSON-lines file there).
# bench_run LABEL ARGS... runs `tessera bench ARGS...` as its own process
# under /usr/bin/time -v and appends its JSON line to $results with
# "label" = LABEL and "time_rss_mb" = the peak RSS the kernel counted
# (shared-library and file pages included).
bench_init() {
  build="${1:-build}"
  shift || true
  sizes=("$@")
  bin="$build/bin/tessera"
  repeats="${REPEATS:-3}"
  read -r -a prefix <<< "${BENCH_PREFIX:-}"
  work="$(mktemp -d "${TMPDIR:-/tmp}/tessera-bench.XXXXXX")"
  trap 'rm -rf "$work"' EXIT
  results="$work/results.jsonl"
}

bench_run() {
  local label="$1"
  shift
  local line rss_kb
  line=$(/usr/bin/time -v -o "$work/time.txt" "${prefix[@]}" "$bin" bench "$@")
  rss_kb=$(awk -F: '/Maximum resident set size/ {gsub(/ /, "", $2); print $2}' "$work/time.txt")
  python3 -c 'import json,sys; r=json.loads(sys.argv[1]); r["label"]=sys.argv[2]; r["time_rss_mb"]=int(sys.argv[3])/1024; print(json.dumps(r))' \
    "$line" "$label" "$rss_kb" >> "$results"
}

# Sets cpu (the model name) and simd (the widest SIMD path this machine
# runs: AVX-512, AVX2 or baseline), printed beside every timing.
bench_machine() {
  cpu="$(lscpu | awk -F: '/Model name/ {gsub(/^ +/, "", $2); print $2; exit}')"
  simd="$(grep -q avx512f /proc/cpuinfo && echo AVX-512 || (grep -q avx2 /proc/cpuinfo && echo AVX2 || echo baseline))"
}

# Prints "WALL_SECONDS PEAK_RSS_MIB" from a /usr/bin/time -v report.
time_figures() {
  python3 - "$1" <<'PY'
import re, sys
t = open(sys.argv[1]).read()
wall = re.search(r'Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)', t).group(1).split(':')
secs = sum(float(v) * 60 ** i for i, v in enumerate(reversed(wall)))
rss = int(re.search(r'Maximum resident set size \(kbytes\): (\d+)', t).group(1)) / 1024
print(f"{secs:.3f} {rss:.1f}")
PY
}
