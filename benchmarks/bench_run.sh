#!/usr/bin/env bash
# The whole pipeline on a synthetic AOI, as a user runs it, under
# /usr/bin/time -v: `tessera synth --size SIZE --images IMAGES` once, then
# `tessera run aoi.json --memory MEMORY` from scratch: wall time, peak RSS,
# and the time and memory of every stage (from summary.json), with the
# figures the synthetic truth checks (median ground truth vs exact truth,
# SGM bad-1, the LiDAR shift recovered against the one injected).
#   benchmarks/bench_run.sh [BUILD_DIR] [SIZE]     (default 5000)
# Environment: IMAGES (default 6: 15 pairs), MEMORY (default 512M),
# THREADS (default 2), BIAS (1: inject RPC biases), BENCH_PREFIX, AOI (a
# folder tessera synth wrote with these settings: used instead of a new one).
set -euo pipefail
source "$(dirname "$0")/common.sh"
bench_init "$@"
size="${sizes[0]:-5000}"
images="${IMAGES:-6}"
memory="${MEMORY:-512M}"
threads="${THREADS:-2}"
bias_flag="--no-bias"
[ "${BIAS:-0}" = 1 ] && bias_flag=""
bench_machine

if [ -n "${AOI:-}" ]; then
  ln -s "$(realpath "$AOI")" "$work/aoi"
else
  echo "making a $size^2 AOI of $images images ..." >&2
  "$bin" synth --out "$work/aoi" --size "$size" --images "$images" $bias_flag --threads "$threads" > /dev/null
fi
echo "running the pipeline (--memory $memory, $threads threads) ..." >&2
/usr/bin/time -v -o "$work/time.txt" "${prefix[@]}" "$bin" run "$work/aoi/aoi.json" --out "$work/run" \
  --memory "$memory" --threads "$threads" > "$work/out.json" 2> "$work/err.txt" || { tail -20 "$work/err.txt" >&2; exit 1; }
python3 - "$work/run/summary.json" $(time_figures "$work/time.txt") "$work/aoi/truth/truth.json" "$size" "$images" "$memory" "$threads" \
  "$cpu" "$simd" <<'PY'
import json, re, statistics, sys
s = json.load(open(sys.argv[1])); truth = json.load(open(sys.argv[4]))
secs, rss = float(sys.argv[2]), float(sys.argv[3])
size, images, memory, threads, cpu, simd = sys.argv[5:]
pairs = len(s["pairs"])
print(f"# tessera run, {size}^2 AOI, {images} images, {pairs} pairs, --memory {memory}, {threads} threads; {cpu}, {simd} path")
print(f"wall {secs:.1f} s ({secs / pairs:.1f} s per pair), peak RSS {rss:.0f} MiB")
for stage in ("keypoints", "adjust", "pairs", "rectify", "match", "dsm", "fuse", "align", "truth", "export", "score", "eval", "report"):
    st = s["stages"].get(stage)
    if st:
        print(f"  {stage:8s} {st['seconds']:8.1f} s  {st['items']:3d} items  peak RSS so far {st['peak_rss_mib']:5.0f} MiB")
per = s["per_pair"]
exact = [p["truth"]["exact_truth"]["median_abs_px"] for p in per.values() if p["truth"].get("exact_truth")]
bad1 = [r["all"]["bad1"] for r in s["evaluation"]["per_pair"] if r["matcher"] == "sgm"]
a = s["stages"]["align"]["summary"]["shift_m"]; b = truth["lidar_shift_m"]
if exact: print(f"ground truth vs exact: median of pair medians {statistics.median(exact):.3f} px")
if bad1: print(f"SGM bad-1 (holes as errors): median over pairs {100 * statistics.median(bad1):.1f}%")
print(f"LiDAR shift recovered ({a['dx']:.3f}, {a['dy']:.3f}, {a['dz']:.3f}) m, injected ({b['dx']:.3f}, {b['dy']:.3f}, {b['dz']:.3f})")
PY
