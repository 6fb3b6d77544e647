#!/usr/bin/env bash
# Side-by-side table for the streaming engine: `tessera bench engine`, y =
# 1.5 x + 2 from chip file to chip file, in
#   floor     the same tile reads and writes on the same chip files in a plain
#             parallel loop, no engine (what any file-backed streamer pays);
#   tessera   the engine (planning, budget, flow graph), under --budget;
# and, with INMEMORY=1, inmemory: a plain parallel loop over pixels held in RAM
# (sizes <= 10000 only). Each run is its own process under /usr/bin/time -v
# (peak RSS as the kernel counts it, shared-library and file pages included),
# from an empty work folder after a sync; runs alternate between the
# implementations, REPEATS times, and the table gives medians, the engine's
# throughput over the floor's, and its peak RSS against budget + 64 MiB.
#   benchmarks/bench_engine.sh [BUILD_DIR] [SIZES...]     (default 5000 10000 20000)
# Environment: REPEATS (default 5); THREADS (default "2"); BUDGET (default
# 128M); INMEMORY (default 0); BENCH_PREFIX, a command to run each case
# under, e.g. BENCH_PREFIX="chrt -f 10" (as root) so that other processes on
# a shared machine do not preempt the timed run.
set -euo pipefail
REPEATS="${REPEATS:-5}"
source "$(dirname "$0")/common.sh"
bench_init "$@"
[ ${#sizes[@]} -eq 0 ] && sizes=(5000 10000 20000)
read -r -a thread_counts <<< "${THREADS:-2}"
budget="${BUDGET:-128M}"
impls=(floor tessera)
[ "${INMEMORY:-0}" = 1 ] && impls=(inmemory floor tessera)

for ((rep = 0; rep < repeats; ++rep)); do
  for size in "${sizes[@]}"; do
    for threads in "${thread_counts[@]}"; do
      for impl in "${impls[@]}"; do
        [ "$impl" = inmemory ] && [ "$size" -gt 10000 ] && continue  # 3.2 GB in RAM: skip
        rm -f "$work"/*.chip "$work"/*.partial-*
        sync
        bench_run "$impl" engine --impl "$impl" --size "$size" --threads "$threads" --budget "$budget" --work-dir "$work"
      done
    done
  done
done

python3 - "$results" "$budget" "$(lscpu | awk -F: '/Model name/ {gsub(/^ +/, "", $2); print $2; exit}')" <<'PY'
import json, statistics, sys
from collections import defaultdict
runs = defaultdict(list)
for line in open(sys.argv[1]):
    r = json.loads(line)
    runs[(r["size"], r["threads"], r["impl"])].append(r)
budget = sys.argv[2]
budget_mib = float(budget[:-1]) * {"K": 1 / 1024, "M": 1, "G": 1024}[budget[-1].upper()]
def med(key, field):
    return statistics.median(r[field] for r in runs[key])
print(f"CPU: {sys.argv[3]}; budget {budget}; medians of {len(next(iter(runs.values())))} alternating runs")
print("| size | threads | impl | seconds | Mpix/s | vs floor | peak RSS MiB | RSS <= budget + 64 MiB |")
print("|---|---|---|---|---|---|---|---|")
order = ["inmemory", "floor", "tessera"]
for (size, threads, impl) in sorted(runs, key=lambda k: (k[0], k[1], order.index(k[2]))):
    key = (size, threads, impl)
    mp = med(key, "mpix_per_s")
    floor = (size, threads, "floor")
    rel = f"{mp / med(floor, 'mpix_per_s'):.2f}" if floor in runs else "-"
    rss = max(r["time_rss_mb"] for r in runs[key])
    ok = ("yes" if rss <= budget_mib + 64 else "NO") if impl == "tessera" else ""
    print(f"| {size}² | {threads} | {impl} | {med(key, 'seconds'):.3f} | {mp:.0f} | {rel} | {rss:.0f} | {ok} |")
PY
