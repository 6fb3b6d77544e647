#!/usr/bin/env bash
# Ground truth from LiDAR, both directions of a SIZE x SIZE pair, as a user
# runs it, under /usr/bin/time -v:
#  1. a synthetic AOI (2 images, true RPCs, no exact points), rectified, and
#     its LiDAR aligned to the true DSM (tessera align) once;
#  2. `tessera truth RECT LIDAR --memory 512M --check-exact 20000`, REPEATS
#     times: seconds, peak RSS, the fast method's rays per second (both
#     directions, 2 cores) beside exact per-pixel ray casting's on 20000 of
#     the same reference rays in the same run, and their agreement.
#   benchmarks/bench_truth.sh [BUILD_DIR] [SIZE]     (default 5000)
# Environment: REPEATS (default 3), THREADS (default 2), BENCH_PREFIX.
set -euo pipefail
source "$(dirname "$0")/common.sh"
bench_init "$@"
size="${sizes[0]:-5000}"
threads="${THREADS:-2}"
bench_machine

echo "making a $size^2 pair (synth, rectify, align) ..." >&2
"$bin" synth --out "$work/aoi" --size "$size" --images 2 --no-bias --no-points --threads "$threads" > /dev/null
read -r hmin hmax < <(python3 -c 'import json,sys; h=json.load(open(sys.argv[1]))["height_range_m"]; print(h[0], h[1])' "$work/aoi/aoi.json")
"$bin" rectify "$work/aoi/images/synth_01.tif" "$work/aoi/images/synth_02.tif" --out "$work/rect" \
  --height-range "$hmin" "$hmax" --threads "$threads" > /dev/null
"$bin" align "$work/aoi/lidar.tif" "$work/aoi/truth/dsm.tif" --out "$work/aligned.tif" --threads "$threads" > /dev/null

for ((rep = 0; rep < repeats; ++rep)); do
  /usr/bin/time -v -o "$work/time.txt" "${prefix[@]}" "$bin" truth "$work/rect" "$work/aligned.tif" --out "$work/gt" \
    --memory 512M --threads "$threads" --check-exact 20000 > "$work/out.json" 2> "$work/err.txt" ||
    { cat "$work/err.txt" >&2; exit 1; }
  python3 - "$work/out.json" "$work/time.txt" >> "$results" <<'PY'
import json, re, sys
j = json.load(open(sys.argv[1])); t = open(sys.argv[2]).read()
wall = re.search(r'Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)', t).group(1).split(':')
secs = sum(float(v) * 60 ** i for i, v in enumerate(reversed(wall)))
rss = int(re.search(r'Maximum resident set size \(kbytes\): (\d+)', t).group(1)) / 1024
print(json.dumps({"seconds": secs, "peak_rss_mb": rss, "rays": j["reference"]["pixels"] + j["secondary"]["pixels"],
                  "rays_seconds": j["rays_seconds"], "rays_per_second": j["rays_per_second"], "exact": j["exact_check"],
                  "lrrl_removed_ref": j["reference"]["lrrl"]["removed_fraction"]}))
PY
done
python3 - "$results" "$size" "$cpu" "$simd" "$threads" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
size, cpu, simd, threads = sys.argv[2:]
med = lambda k: statistics.median(r[k] for r in rows)
e = rows[-1]["exact"]
print(f"# tessera truth, {size}^2 pair both ways, {threads} threads, --memory 512M; {cpu}, {simd} path; median of {len(rows)}")
print(f"wall {med('seconds'):.1f} s (rays {med('rays_seconds'):.1f} s), peak RSS {med('peak_rss_mb'):.0f} MiB, "
      f"{med('rays'):.0f} rays at {med('rays_per_second') / 1e6:.2f} M rays/s")
print(f"exact per-pixel ray casting on {e['rays']} of the reference rays: {e['exact_rays_per_second'] / 1e6:.3f} M rays/s "
      f"(fast/exact {med('rays_per_second') / e['exact_rays_per_second']:.1f}x); max |D_fast - D_exact| "
      f"{e['max_abs_difference_px']:.2e} px, mean {e['mean_abs_difference_px']:.2e}; {e['only_fast']} only fast, {e['only_exact']} only exact")
PY
