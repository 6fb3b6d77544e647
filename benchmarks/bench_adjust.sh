#!/usr/bin/env bash
# The bundle adjustment of RPC biases as a user runs it: `tessera synth`
# makes an AOI of IMAGES images (biases injected), then `tessera adjust`
# runs on it under /usr/bin/time -v: wall time and its parts (keypoints,
# tie points, the Ceres solve), tracks and observations, peak RSS, and the
# residuals before and after. (How close the biases come to the injected ones
# up to the gauge, a common world shift, is bundle_adjust_test.cpp's check.)
#   benchmarks/bench_adjust.sh [BUILD_DIR] [SIZE]     (default 900)
# Environment: IMAGES (default 50: 17700 tracks at SIZE 900, 37700 at 1200),
# KEYPOINTS (per window, default the tool's), THREADS (default 2), MEMORY
# (default 512M), BENCH_PREFIX, AOI (a folder
# `tessera synth --no-points` wrote with these settings: used instead of a new one).
set -euo pipefail
source "$(dirname "$0")/common.sh"
bench_init "$@"
size="${sizes[0]:-900}"
images="${IMAGES:-50}"
threads="${THREADS:-2}"
memory="${MEMORY:-512M}"
keypoint_option=()
[ -n "${KEYPOINTS:-}" ] && keypoint_option=(--keypoints "$KEYPOINTS")
bench_machine

if [ -n "${AOI:-}" ]; then
  ln -s "$(realpath "$AOI")" "$work/aoi"
else
  echo "making a $size^2 AOI of $images images ..." >&2
  "$bin" synth --out "$work/aoi" --size "$size" --images "$images" --no-points --threads "$threads" > /dev/null
fi
read -r hmin hmax < <(python3 -c 'import json,sys; h=json.load(open(sys.argv[1]))["height_range_m"]; print(h[0], h[1])' "$work/aoi/aoi.json")
echo "adjusting ..." >&2
/usr/bin/time -v -o "$work/time.txt" "${prefix[@]}" "$bin" adjust "$work/aoi/images" --out "$work/adjusted" \
  --height-range "$hmin" "$hmax" --threads "$threads" --memory "$memory" "${keypoint_option[@]}" > "$work/adjust.json" 2> "$work/err.txt" ||
  { tail -5 "$work/err.txt" >&2; exit 1; }
python3 - "$work/adjust.json" $(time_figures "$work/time.txt") "$size" "$images" "$threads" "$memory" \
  "$cpu" "$simd" <<'PY'
import json, sys
a = json.load(open(sys.argv[1]))
secs, rss = float(sys.argv[2]), float(sys.argv[3])
size, images, threads, memory, cpu, simd = sys.argv[4:]
s = a["seconds"]
print(f"# tessera adjust, {images} images of {size}^2, {threads} threads, --memory {memory}; {cpu}, {simd} path")
print(f"wall {secs:.1f} s, peak RSS {rss:.0f} MiB: keypoints {s['detect']:.1f} s, tie points {s['match']:.1f} s, "
      f"solve {s['solve']:.2f} s")
print(f"{a['tracks']} tracks ({a['tracks_by_views']}), {a['observations']} observations, {a['outliers']} outliers, "
      f"{len(a['pairs'])} pairs with tie points, {a['keypoints_per_window']} keypoints per window at most")
print(f"residual median {a['before']['median_px']:.3f} -> {a['after']['median_px']:.3f} px, "
      f"RMS {a['before']['rms_px']:.3f} -> {a['after']['rms_px']:.3f} px")
PY
