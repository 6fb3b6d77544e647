#!/usr/bin/env bash
# Side-by-side table for the SGM matcher:
# `tessera bench sgm` on the synthetic textured pair, D = 128, in
#   tessera      our SGM (8 paths, census 9x7) streamed by the engine in
#                tiles of 500 under --budget 512M;
#   tessera-mgm  the same with MGM's aggregation (8 paths, two predecessors each);
#   opencv-sgbm  OpenCV StereoSGBM MODE_SGBM (5 paths, single pass);
#   opencv-3way  MODE_SGBM_3WAY (3 paths);
#   opencv-hh    MODE_HH (8 paths; whole cost volume, so sizes <= 1000 only);
# at each size with 1 and 2 threads, then a memory case: our
# matcher on a 5000 x 5000 pair streamed from and to chip files under
# --budget 256M. Each run is its own process under /usr/bin/time -v (peak
# RSS as the kernel counts it). Runs are repeated REPEATS times, interleaved,
# and the median is printed; "per path" is MDE/s times the path count, and
# "<path>/x" is our MDE/s on that SIMD path over the row's.
#   benchmarks/bench_sgm.sh [BUILD_DIR] [SIZES...]
# Environment: REPEATS (default 3); SIMD, the SIMD paths of our matcher to
# run side by side (default "auto", the best this CPU has; e.g.
# SIMD="avx2 avx512" on a machine with AVX-512 times both; the files case
# runs on the first); BENCH_PREFIX, a command to run each case
# under, e.g. BENCH_PREFIX="chrt -f 10" (as root) so that other processes on
# a shared 2-core machine do not preempt the timed run.
set -euo pipefail
source "$(dirname "$0")/common.sh"
bench_init "$@"
[ ${#sizes[@]} -eq 0 ] && sizes=(1000 5000)
read -r -a simd_paths <<< "${SIMD:-auto}"

for ((rep = 0; rep < repeats; ++rep)); do
  for size in "${sizes[@]}"; do
    for threads in 1 2; do
      for simd in "${simd_paths[@]}"; do
        for impl in tessera tessera-mgm; do
          bench_run "$impl $simd" sgm --disparities 128 --impl "$impl" --simd "$simd" --size "$size" \
            --threads "$threads" --budget 512M
        done
      done
      for impl in opencv-sgbm opencv-3way opencv-hh; do
        [ "$impl" = opencv-hh ] && [ "$size" -gt 1000 ] && continue
        bench_run "$impl" sgm --disparities 128 --impl "$impl" --size "$size" --threads "$threads" --budget 512M
      done
    done
  done
  bench_run "tessera ${simd_paths[0]} files 256M" sgm --disparities 128 --impl tessera --simd "${simd_paths[0]}" \
    --size 5000 --threads 2 --budget 256M --files --work-dir "$work"
done

python3 - "$results" "${simd_paths[@]}" <<'PY'
import json, statistics, sys
from collections import defaultdict
simd_paths = sys.argv[2:]
paths = {"tessera": 8, "tessera-mgm": 8, "opencv-sgbm": 5, "opencv-3way": 3, "opencv-hh": 8}
runs = defaultdict(list)
for line in open(sys.argv[1]):
    r = json.loads(line)
    runs[(r["size"], r["threads"], r["label"])].append(r)
def med(key, field):
    return statistics.median(r[field] for r in runs[key])
ours = [f"tessera {p}" for p in simd_paths]
order = ours + [f"tessera-mgm {p}" for p in simd_paths] + ["opencv-sgbm", "opencv-3way", "opencv-hh", f"tessera {simd_paths[0]} files 256M"]
ratios = "".join(f" {p + '/x':>10}" for p in simd_paths)
print(f"{'size':>6} {'thr':>3} {'impl':<26} {'seconds':>8} {'MDE/s':>7} {'per path':>8}{ratios} {'rss_mb':>7}")
for key in sorted(runs, key=lambda k: (k[0], k[1], order.index(k[2]))):
    size, threads, label = key
    mde = med(key, "mde_per_s")
    ratio = ""
    for o in ours:
        mine = (size, threads, o)
        ratio += f" {med(mine, 'mde_per_s') / mde:>10.2f}" if mine in runs else f" {'-':>10}"
    per_path = mde * paths[runs[key][0]["impl"]]
    simd = runs[key][0].get("simd")
    name = label if simd is None or simd in label else f"{label} ({simd})"
    print(f"{size:>6} {threads:>3} {name:<26} {med(key, 'seconds'):>8.3f} {mde:>7.0f} {per_path:>8.0f}{ratio} "
          f"{max(r['time_rss_mb'] for r in runs[key]):>7.1f}")
PY
