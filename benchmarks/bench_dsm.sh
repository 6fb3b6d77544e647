#!/usr/bin/env bash
# The DSM stages side by side, each run its own process under /usr/bin/time -v:
#  1. a synthetic AOI of SIZE x SIZE (2 images, true RPCs), rectified and
#     matched (SGM over the RPC bounds) once;
#  2. the pairwise DSM of that pair, `tessera bench dsm`:
#       memory   the floor: everything in memory, every pixel triangulated
#                once, one counting sort (no residual pass);
#       tessera  the streamed gather under --budget (with its residual pass);
#     REPEATS times, interleaved, medians; "same" says the DSMs are equal bits;
#  3. `tessera dsm` as a user runs it (--memory 256M): seconds, peak RSS;
#  4. the rasterization step against GDAL's gdal_grid on the same points
#     (tessera dsm --points, residual filter off, converted to CSV): the
#     floor's points-to-medians time (rasterize_s) against gdal_grid's
#     "average" within half a cell of each cell centre on the same grid
#     (gdal_grid has no median; a disc, not the cell);
#  5. `tessera fuse` of N copies of a 2000 x 2000 cut of that DSM at
#     --memory 128M for N = 10, 25, 50: seconds (linear in N?) and peak RSS.
#   benchmarks/bench_dsm.sh [BUILD_DIR] [SIZE]     (default 5000)
# Environment: REPEATS (default 3), THREADS (default 2), BENCH_PREFIX.
set -euo pipefail
source "$(dirname "$0")/common.sh"
bench_init "$@"
size="${sizes[0]:-5000}"
threads="${THREADS:-2}"
bench_machine

# Runs a tessera command under /usr/bin/time -v; prints "seconds peak_rss_mb".
timed() {
  /usr/bin/time -v -o "$work/time.txt" "${prefix[@]}" "$bin" "$@" > "$work/out.txt" 2> "$work/err.txt" ||
    { cat "$work/err.txt" >&2; exit 1; }
  awk -F': ' '/Elapsed \(wall clock\)/ {n = split($2, t, ":"); s = (n == 3) ? t[1] * 3600 + t[2] * 60 + t[3] : t[1] * 60 + t[2]}
              /Maximum resident set size/ {r = $2 / 1024} END {printf "%.2f %.0f\n", s, r}' "$work/time.txt"
}

echo "making a $size^2 pair (synth, rectify, match) ..." >&2
"$bin" synth --out "$work/aoi" --size "$size" --images 2 --no-bias --threads "$threads" > /dev/null
read -r hmin hmax < <(python3 -c 'import json,sys; h=json.load(open(sys.argv[1]))["height_range_m"]; print(h[0], h[1])' "$work/aoi/aoi.json")
"$bin" rectify "$work/aoi/images/synth_01.tif" "$work/aoi/images/synth_02.tif" --out "$work/rect" \
  --height-range "$hmin" "$hmax" --threads "$threads" > /dev/null
"$bin" match "$work/rect/ref_rect.tif" "$work/rect/sec_rect.tif" "$work/disparity.tif" --ranges "$work/rect/tiles.json" \
  --range-source rpc --threads "$threads" > /dev/null 2>&1

for ((rep = 0; rep < repeats; ++rep)); do
  bench_run memory dsm --impl memory --work-dir "$work" --threads "$threads" --budget 256M
  bench_run tessera dsm --impl tessera --work-dir "$work" --threads "$threads" --budget 256M
done
read -r dsm_s dsm_rss < <(timed dsm "$work/rect" "$work/disparity.tif" --out "$work/dsm.tif" --memory 256M --threads "$threads")
points=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["points"])' "$work/dsm.json")

timed dsm "$work/rect" "$work/disparity.tif" --out "$work/dsm_all.tif" --max-residual -1 --points "$work/points.ply" \
  --memory 256M --threads "$threads" > /dev/null
python3 - "$work/points.ply" "$work/points.csv" "$work/dsm_all.json" "$work/grid.txt" <<'PY'
import json, struct, sys
ply, csv, summary, grid = sys.argv[1:]
data = open(ply, 'rb').read()
start = data.index(b'end_header\n') + len(b'end_header\n')
with open(csv, 'w') as f:
    f.write('x,y,z\n')
    for x, y, z, r in struct.iter_unpack('<ddff', data[start:]):
        f.write(f'{x:.3f},{y:.3f},{z:.3f}\n')
g = json.load(open(summary))['grid']; gt = g['geotransform']
open(grid, 'w').write(f"{gt[0]} {gt[0] + gt[1] * g['width']} {gt[3] + gt[5] * g['height']} {gt[3]} {g['width']} {g['height']} {gt[1] / 2}\n")
PY
printf '<OGRVRTDataSource><OGRVRTLayer name="points"><SrcDataSource>%s</SrcDataSource><GeometryType>wkbPoint</GeometryType><GeometryField encoding="PointFromColumns" x="x" y="y" z="z"/></OGRVRTLayer></OGRVRTDataSource>' \
  "$work/points.csv" > "$work/points.vrt"
read -r xmin xmax ymin ymax gw gh radius < "$work/grid.txt"
/usr/bin/time -v -o "$work/time.txt" gdal_grid -q -a "average:radius1=$radius:radius2=$radius:min_points=1:nodata=-9999" \
  -txe "$xmin" "$xmax" -tye "$ymax" "$ymin" -outsize "$gw" "$gh" -ot Float32 -l points "$work/points.vrt" "$work/gdal_grid.tif"
read -r grid_s grid_rss < <(awk -F': ' '/Elapsed \(wall clock\)/ {n = split($2, t, ":"); s = (n == 3) ? t[1] * 3600 + t[2] * 60 + t[3] : t[1] * 60 + t[2]}
                                   /Maximum resident set size/ {r = $2 / 1024} END {printf "%.2f %.0f\n", s, r}' "$work/time.txt")

gdal_translate -q -srcwin 0 0 2000 2000 "$work/dsm.tif" "$work/cut.tif"
fuse_rows=""
for n in 10 25 50; do
  rm -f "$work"/copy_*.tif
  for ((k = 0; k < n; ++k)); do cp "$work/cut.tif" "$work/copy_$k.tif"; done
  read -r s r < <(timed fuse "$work"/copy_*.tif --out "$work/fused.tif" --memory 128M --threads "$threads")
  fuse_rows+="| $n | $s | $r |"$'\n'
done

python3 - "$results" "$cpu" "$simd" "$threads" "$size" "$dsm_s" "$dsm_rss" "$points" "$fuse_rows" "$grid_s" "$grid_rss" <<'PY'
import json, statistics, sys
from collections import defaultdict
results, cpu, simd, threads, size, dsm_s, dsm_rss, points, fuse_rows, grid_s, grid_rss = sys.argv[1:]
runs = defaultdict(list)
for line in open(results):
    r = json.loads(line)
    runs[r["label"]].append(r)
med = lambda label, f: statistics.median(r[f] for r in runs[label])
print(f"CPU: {cpu}; SIMD path: {simd}; {threads} threads; synthetic pair {size}^2, rectified {runs['tessera'][0]['rectified']}")
print("| pairwise DSM | seconds | peak RSS MiB | points | triangulations | vs floor |")
print("|---|---|---|---|---|---|")
floor = med("memory", "seconds")
for label in ("memory", "tessera"):
    print(f"| {label} | {med(label, 'seconds'):.2f} | {med(label, 'time_rss_mb'):.0f} | {runs[label][0]['points']} | "
          f"{runs[label][0]['triangulations']} | {med(label, 'seconds') / floor:.2f}x |")
print(f"same DSM bits: {all(r.get('same', False) for r in runs['tessera'])}")
print(f"tessera dsm --memory 256M: {dsm_s} s, peak RSS {dsm_rss} MiB, {points} points")
raster = med("memory", "rasterize_s")
print(f"rasterization of {runs['memory'][0]['points']} points: the floor's counting sort + medians {raster:.3f} s (one thread); "
      f"gdal_grid average {grid_s} s, peak RSS {grid_rss} MiB: {float(grid_s) / raster:.0f}x")
print("| fuse N x 2000^2 at --memory 128M | seconds | peak RSS MiB |")
print("|---|---|---|")
print(fuse_rows, end="")
PY
