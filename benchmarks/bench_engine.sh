#!/usr/bin/env bash
# Side-by-side table for the streaming engine (issue: foundation):
# `tessera bench engine` streamed chip-to-chip vs the in-memory loop, for
# several chip sizes and budgets, each run in its own process under
# /usr/bin/time -v (peak RSS as the kernel counts it, file pages included).
#   benchmarks/bench_engine.sh [BUILD_DIR] [SIZES...]
set -euo pipefail
build="${1:-build}"
shift || true
sizes=("${@:-5000 10000 20000}")
[ $# -eq 0 ] && sizes=(5000 10000 20000)
bin="$build/bin/tessera"
work="$(mktemp -d "${TMPDIR:-/tmp}/tessera-bench.XXXXXX")"
trap 'rm -rf "$work"' EXIT

printf "%-9s %-7s %7s %7s %8s %10s %10s %9s\n" impl size threads budget seconds mpix_per_s s_per_mpix rss_mb
for size in "${sizes[@]}"; do
  for threads in 1 2; do
    for impl in inmemory tessera; do
      [ "$impl" = inmemory ] && [ "$size" -gt 10000 ] && continue  # 3.2 GB in RAM: skip
      line=$(/usr/bin/time -v -o "$work/time.txt" "$bin" bench engine --impl "$impl" --size "$size" \
               --threads "$threads" --budget 128M --work-dir "$work")
      rss_kb=$(awk -F: '/Maximum resident set size/ {gsub(/ /, "", $2); print $2}' "$work/time.txt")
      python3 - "$line" "$rss_kb" <<'PY'
import json, sys
r = json.loads(sys.argv[1]); rss = int(sys.argv[2]) / 1024
print(f"{r['impl']:<9} {r['size']:<7} {r['threads']:>7} {r['budget_mb']:>6.0f}M {r['seconds']:>8.3f} "
      f"{r['mpix_per_s']:>10.1f} {r['seconds'] / (r['size']**2 / 1e6):>10.5f} {rss:>9.1f}")
PY
      rm -f "$work"/*.chip
    done
  done
done
