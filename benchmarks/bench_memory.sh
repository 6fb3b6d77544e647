#!/usr/bin/env bash
# Does every streaming command honour --memory? For each image size and
# budget, the peak resident set (/usr/bin/time -v: shared-library and file
# pages included) of
#   synth     a synthetic AOI of two images (it also makes the inputs below)
#   rectify   the pair, tile-to-chip (--height-range from the AOI)
#   match     SGM on the rectified pair, per-tile ranges from tiles.json
#   remap     the reference image through its forward map (GeoTIFF -> chip)
#   demo      the main job at that size
# against the allowance budget + 64 MiB beyond the binary's own baseline
# with its libraries loaded (`tessera quicklook --help` loads GDAL and
# OpenCV and does nothing else). Prints one table: seconds, peak RSS, the
# excess over the budget beyond the baseline, and ok / OVER.
#   benchmarks/bench_memory.sh [BUILD_DIR] [SIZES...]     (default 1500 3000 5000)
# Environment: BUDGETS (default "128M 512M"), THREADS (default 2).
set -euo pipefail
source "$(dirname "$0")/common.sh"
bench_init "$@"
[ ${#sizes[@]} -eq 0 ] && sizes=(1500 3000 5000)
read -r -a budgets <<< "${BUDGETS:-128M 512M}"
threads="${THREADS:-2}"

# Runs a command under /usr/bin/time -v; appends "label size budget seconds rss_kb status".
measure() {
  local label="$1" size="$2" budget="$3"
  shift 3
  local status=0
  /usr/bin/time -v -o "$work/time.txt" "${prefix[@]}" "$@" > "$work/out.txt" 2>&1 || status=$?
  local rss secs
  rss=$(awk -F: '/Maximum resident set size/ {gsub(/ /, "", $2); print $2}' "$work/time.txt")
  secs=$(awk '/Elapsed \(wall clock\)/ {print $NF}' "$work/time.txt" |
         awk -F: '{ if (NF == 3) print $1 * 3600 + $2 * 60 + $3; else print $1 * 60 + $2 }')
  echo "$label $size $budget $secs $rss $status" >> "$work/rows.txt"
  if [ "$status" -ne 0 ]; then
    echo "$label $size $budget failed (exit $status):" >&2
    tail -3 "$work/out.txt" >&2
  fi
}

measure baseline 0 0 "$bin" quicklook --help
for size in "${sizes[@]}"; do
  aoi="$work/aoi-$size"
  for budget in "${budgets[@]}"; do
    rm -rf "$aoi" "$work/rect-$size" "$work"/*.tif "$work"/*.chip "$work/demo-$size"
    sync
    measure synth "$size" "$budget" "$bin" synth --out "$aoi" --size "$size" --images 2 --memory "$budget" --threads "$threads"
    read -r hmin hmax < <(python3 -c 'import json,sys; h=json.load(open(sys.argv[1]))["height_range_m"]; print(h[0], h[1])' "$aoi/aoi.json")
    measure rectify "$size" "$budget" "$bin" rectify "$aoi/images/synth_01.tif" "$aoi/images/synth_02.tif" \
      --out "$work/rect-$size" --height-range "$hmin" "$hmax" --memory "$budget" --threads "$threads"
    measure match "$size" "$budget" "$bin" match "$work/rect-$size/ref_rect.tif" "$work/rect-$size/sec_rect.tif" \
      "$work/disparity.tif" --ranges "$work/rect-$size/tiles.json" --range-source rpc --memory "$budget" --threads "$threads"
    measure remap "$size" "$budget" "$bin" remap "$aoi/images/synth_01.tif" "$work/rect-$size/ref_map.tif" \
      "$work/remapped.chip" --memory "$budget" --threads "$threads"
    measure demo "$size" "$budget" "$bin" demo --out "$work/demo-$size" --size "$size" --memory "$budget" --threads "$threads"
  done
done

python3 - "$work/rows.txt" "$(lscpu | awk -F: '/Model name/ {gsub(/^ +/, "", $2); print $2; exit}')" "$threads" <<'PY'
import sys
rows = [l.split() for l in open(sys.argv[1])]
base = next(int(r[4]) for r in rows if r[0] == "baseline") / 1024
def mib(text):
    units = {"K": 1 / 1024, "M": 1, "G": 1024}
    return float(text[:-1]) * units[text[-1].upper()] if text[-1].upper() in units else float(text) / 2**20
print(f"CPU: {sys.argv[2]}; {sys.argv[3]} threads; baseline (binary + libraries loaded): {base:.0f} MiB; "
      f"allowance: budget + 64 MiB beyond it")
print(f"| command | size | --memory | s | peak RSS MiB | over budget beyond baseline, MiB | |")
print(f"|---|---|---|---|---|---|---|")
for label, size, budget, secs, rss, status in rows:
    if label == "baseline":
        continue
    rss_mib = int(rss) / 1024
    excess = rss_mib - base - mib(budget)
    verdict = "FAILED" if status != "0" else ("ok" if excess <= 64 else "OVER")
    print(f"| {label} | {size}² | {budget} | {float(secs):.1f} | {rss_mib:.0f} | {excess:+.0f} | {verdict} |")
PY
