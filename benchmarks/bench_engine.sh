#!/usr/bin/env bash
# Side-by-side table for the streaming engine:
# `tessera bench engine` in three implementations of y = 1.5 x + 2,
#   inmemory  a plain parallel loop over pixels held in RAM (the ceiling);
#   floor     the same tile reads and writes on the same chip files in a plain
#             parallel loop, no engine (what the page cache costs any
#             file-backed streamer);
#   tessera   the engine, chip file to chip file, under --budget 128M;
# for several chip sizes and 1 and 2 threads. Each run is its own process
# under /usr/bin/time -v (peak RSS as the kernel counts it, shared-library and
# file pages included). Runs are repeated REPEATS times, interleaved, from an
# empty work folder after a sync, and the median is printed.
#   benchmarks/bench_engine.sh [BUILD_DIR] [SIZES...]
# Environment: REPEATS (default 3); BENCH_PREFIX, a command to run each case
# under, e.g. BENCH_PREFIX="chrt -f 10" (as root) so that other processes on
# a shared 2-core machine do not preempt the timed run.
set -euo pipefail
source "$(dirname "$0")/common.sh"
bench_init "$@"
[ ${#sizes[@]} -eq 0 ] && sizes=(5000 10000 20000)

for ((rep = 0; rep < repeats; ++rep)); do
  for size in "${sizes[@]}"; do
    for threads in 1 2; do
      for impl in inmemory floor tessera; do
        [ "$impl" = inmemory ] && [ "$size" -gt 10000 ] && continue  # 3.2 GB in RAM: skip
        rm -f "$work"/*.chip "$work"/*.partial-*
        sync
        bench_run "$impl" engine --impl "$impl" --size "$size" --threads "$threads" --budget 128M --work-dir "$work"
      done
    done
  done
done

python3 - "$results" <<'PY'
import json, statistics, sys
from collections import defaultdict
runs = defaultdict(list)
for line in open(sys.argv[1]):
    r = json.loads(line)
    runs[(r["size"], r["threads"], r["impl"])].append(r)
def med(key, field):
    return statistics.median(r[field] for r in runs[key])
print(f"{'size':>6} {'thr':>3} {'impl':<9} {'seconds':>8} {'Mpix/s':>8} {'s/Mpix':>9} {'vs floor':>8} {'vs inmem':>8} {'rss_mb':>7}")
for (size, threads, impl) in sorted(runs, key=lambda k: (k[0], k[1], ["inmemory", "floor", "tessera"].index(k[2]))):
    key = (size, threads, impl)
    mp = med(key, "mpix_per_s")
    rel = lambda other: f"{mp / med((size, threads, other), 'mpix_per_s'):.2f}" if (size, threads, other) in runs else "-"
    print(f"{size:>6} {threads:>3} {impl:<9} {med(key, 'seconds'):>8.4f} {mp:>8.0f} "
          f"{med(key, 'seconds') / (size * size / 1e6):>9.6f} {rel('floor'):>8} {rel('inmemory'):>8} "
          f"{max(r['time_rss_mb'] for r in runs[key]):>7.1f}")
PY
