#!/usr/bin/env bash
# Side-by-side table for the remap kernel: a SIZE x SIZE float32
# image through a rotation (20 deg) + shear (0.15) map, bilinear.
#   * opencv  : cv::remap in memory (best of 3 warm calls; first call noted)
#   * tessera : raster::remap's kernel over the tiles in memory (same timing)
#   * tessera bench --files : the whole job, chip files -> chip file (job time)
#   * tessera remap (chip) : the command, chip files -> chip file
#   * tessera remap (tif)  : the command, TIFF inputs -> TIFF (uncompressed,
#                            through GDAL, as vips writes it)
#   * vips mapim (tif) / (.v) : file to file, from TIFF inputs / vips' own files
# Every row runs in its own process under /usr/bin/time -v: "wall" is the
# process's wall time (start-up included), "peak RSS" the kernel's count
# (file-backed pages included; /usr/bin/time's KiB / 1024 = MiB). File-to-file rows run REPS times (default 3)
# and report the median wall time and the largest peak RSS; the ratios
# compare process wall times, like for like (TIFF vs TIFF, chip vs .v) and
# across. The machine may be shared: repeat, and trust memory over seconds.
#   benchmarks/bench_remap.sh [BUILD_DIR] [SIZE] [REPS]
# Environment: BENCH_PREFIX, a command every timed row runs under, e.g.
# BENCH_PREFIX="chrt -f 10" (as root) on a shared machine, for both sides.
set -euo pipefail
read -r -a prefix <<< "${BENCH_PREFIX:-}"
build="${1:-build}"
size="${2:-5000}"
reps="${3:-3}"
bin="$build/bin/tessera"
command -v vips >/dev/null || { echo "vips not found: apt-get install libvips-tools" >&2; exit 1; }
work="$(mktemp -d "${TMPDIR:-/tmp}/tessera-bench-remap.XXXXXX")"
trap 'rm -rf "$work"' EXIT
mpix=$(python3 -c "print($size * $size / 1e6)")

# Inputs: generated (streamed) by the bench case itself, then converted for vips.
"$bin" bench remap --impl tessera --files --size "$size" --work-dir "$work" > /dev/null
"$bin" convert "$work/remap_src.chip" "$work/src.tif" --compression none > /dev/null
"$bin" convert "$work/remap_map.chip" "$work/map.tif" --compression none > /dev/null
vips copy "$work/src.tif" "$work/src.v"
vips copy "$work/map.tif" "$work/map.v"
rm -f "$work/remap_out.chip"

rss_of() { awk -F: '/Maximum resident set size/ {gsub(/ /, "", $2); print $2 / 1024}' "$1"; }
wall_of() {  # "Elapsed (wall clock) time (h:mm:ss or m:ss): 0:01.23"
  awk '/Elapsed \(wall clock\)/ {t=$NF; n=split(t, p, ":"); s=0; for (i=1; i<=n; i++) s = s*60 + p[i]; print s}' "$1"
}

# rows: label|threads|budget|seconds (job)|Mpix/s|peak RSS MB|note|wall (median)
rows="$work/rows.txt"
: > "$rows"

bench_row() {  # label threads budget args...  (one run; bench's own timing)
  local label="$1" threads="$2" budget="$3"; shift 3
  local line
  line=$(/usr/bin/time -v -o "$work/time.txt" "${prefix[@]}" "$bin" bench remap --size "$size" --threads "$threads" \
           --budget "$budget" --work-dir "$work" "$@")
  python3 - "$line" "$(rss_of "$work/time.txt")" "$label" "$budget" "$(wall_of "$work/time.txt")" >> "$rows" <<'PY'
import json, sys
r = json.loads(sys.argv[1]); rss = float(sys.argv[2]); wall = float(sys.argv[5])
first = r.get("first_call_seconds")
if first is not None:
    note = f"first call {first:.3f} s"
else:
    note = f"accounted peak {r.get('accounted_peak_mb', 0):.0f} MB"
note += ", GDAL loaded" if r.get("gdal_loaded") else ", no GDAL"
print(f"{sys.argv[3]}|{r['threads']}|{sys.argv[4]}|{r['seconds']:.3f}|{r['mpix_per_s']:.1f}|{rss:.0f}|{note}|{wall:.3f}")
PY
  rm -f "$work/remap_out.chip"
}

# process_row label threads budget output cmd...: REPS runs of a file-to-file
# command; median wall, largest RSS.
process_row() {
  local label="$1" threads="$2" budget="$3" output="$4"; shift 4
  local walls="" rsss=""
  for _ in $(seq "$reps"); do
    rm -f "$output"
    /usr/bin/time -v -o "$work/time.txt" "${prefix[@]}" "$@" > /dev/null
    walls="$walls $(wall_of "$work/time.txt")"
    rsss="$rsss $(rss_of "$work/time.txt")"
  done
  rm -f "$output"
  python3 - "$label" "$threads" "$budget" "$mpix" "$walls" "$rsss" >> "$rows" <<'PY'
import statistics, sys
label, thr, budget, mpix = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
walls = [float(w) for w in sys.argv[5].split()]; rss = max(float(r) for r in sys.argv[6].split())
w = statistics.median(walls)
runs = " ".join(f"{x:.2f}" for x in walls)
print(f"{label}|{thr}|{budget}|{w:.3f}|{mpix / w if w > 0 else 0:.1f}|{rss:.0f}|process wall, runs {runs}|{w:.3f}")
PY
}

for t in 1 2; do bench_row "opencv (memory)" "$t" 256M --impl opencv; done
for t in 1 2; do bench_row "tessera (memory)" "$t" 256M --impl tessera; done
bench_row "tessera bench --files" 2 128M --impl tessera --files
bench_row "tessera bench --files" 2 32M --impl tessera --files

remap="$bin remap --threads 2 --tile 500"
process_row "tessera remap (chip)" 2 128M "$work/out.chip" \
  $remap --memory 128M "$work/remap_src.chip" "$work/remap_map.chip" "$work/out.chip"
process_row "tessera remap (chip)" 2 32M "$work/out.chip" \
  $remap --memory 32M "$work/remap_src.chip" "$work/remap_map.chip" "$work/out.chip"
process_row "tessera remap (tif)" 2 128M "$work/out.tif" \
  $remap --memory 128M --compression none "$work/src.tif" "$work/map.tif" "$work/out.tif"
process_row "tessera remap (tif)" 2 32M "$work/out.tif" \
  $remap --memory 32M --compression none "$work/src.tif" "$work/map.tif" "$work/out.tif"
VIPS_CONCURRENCY=2 process_row "vips mapim (tif)" 2 - "$work/out.tif" \
  vips mapim "$work/src.tif" "$work/out.tif" "$work/map.tif" --interpolate bilinear
VIPS_CONCURRENCY=2 process_row "vips mapim (.v)" 2 - "$work/out.v" \
  vips mapim "$work/src.v" "$work/out.v" "$work/map.v" --interpolate bilinear
process_row "tessera --version" - - "$work/none" "$bin" --version

python3 - "$rows" "$size" <<'PY'
import sys
rows = [l.rstrip("\n").split("|") for l in open(sys.argv[1])]
print(f"remap {sys.argv[2]} x {sys.argv[2]} float32, rotation+shear, bilinear")
print(f"{'implementation':<22} {'thr':>3} {'budget':>6} {'seconds':>8} {'Mpix/s':>8} {'peakRSS MiB':>11}  note")
for r in rows:
    print(f"{r[0]:<22} {r[1]:>3} {r[2]:>6} {r[3]:>8} {r[4]:>8} {r[5]:>11}  {r[6]}")
def find(label, thr="2", budget=None, col=3):
    for r in rows:
        if r[0] == label and (thr is None or r[1] == thr) and (budget is None or r[2] == budget):
            return float(r[col])
    raise SystemExit(f"no row {label} {thr} {budget}")
cv2, ts2 = find("opencv (memory)"), find("tessera (memory)")
print(f"kernel, 2 threads: tessera / opencv throughput = {cv2 / ts2:.2f}")
vt, vv = find("vips mapim (tif)"), find("vips mapim (.v)")
print("file to file, 2 threads, process wall (start-up included), vips / tessera:")
for budget in ("128M", "32M"):
    tc, tt = find("tessera remap (chip)", budget=budget), find("tessera remap (tif)", budget=budget)
    print(f"  --memory {budget:>4}: tif->tif {vt / tt:.2f}   chip vs .v {vv / tc:.2f}   "
          f"(chip vs vips tif {vt / tc:.2f}, tif vs vips .v {vv / tt:.2f})")
for budget, limit in (("128M", 128 + 64), ("32M", 64)):
    for label in ("tessera remap (chip)", "tessera remap (tif)", "tessera bench --files"):
        rss = find(label, budget=budget, col=5)
        print(f"  peak RSS {label:<22} --memory {budget:>4}: {rss:.0f} MiB (target <= {limit} MiB)")
print(f"start-up: tessera --version {find('tessera --version', thr=None):.3f} s wall, "
      f"{find('tessera --version', thr=None, col=5):.0f} MiB peak RSS")
PY
