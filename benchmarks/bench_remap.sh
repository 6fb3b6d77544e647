#!/usr/bin/env bash
# Side-by-side table for the remap kernel (issue 3): a SIZE x SIZE float32
# image through a rotation (20 deg) + shear (0.15) map, bilinear.
#   * opencv  : cv::remap in memory (best of 3 warm calls; first call noted)
#   * tessera : raster::remap streamed over in-memory rasters (same timing)
#   * tessera --files : the whole job, chip files -> chip file, one run
#   * vips mapim : file to file, from TIFF inputs and from vips' .v files
# Every row runs in its own process under /usr/bin/time -v (peak RSS as the
# kernel counts it, file-backed pages included).
#   benchmarks/bench_remap.sh [BUILD_DIR] [SIZE]
set -euo pipefail
build="${1:-build}"
size="${2:-5000}"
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

rows="$work/rows.txt"
: > "$rows"
bench_row() {  # label threads budget args...
  local label="$1" threads="$2" budget="$3"; shift 3
  local line
  line=$(/usr/bin/time -v -o "$work/time.txt" "$bin" bench remap --size "$size" --threads "$threads" \
           --budget "$budget" --work-dir "$work" "$@")
  python3 - "$line" "$(rss_of "$work/time.txt")" "$label" "$budget" "$(wall_of "$work/time.txt")" >> "$rows" <<'PY'
import json, sys
r = json.loads(sys.argv[1]); rss = float(sys.argv[2]); wall = float(sys.argv[5])
first = r.get("first_call_seconds")
if first is not None:
    note = f"first call {first:.3f} s"
else:
    note = f"process wall {wall:.2f} s, accounted peak {r.get('accounted_peak_mb', 0):.0f} MB"
print(f"{sys.argv[3]}|{r['threads']}|{sys.argv[4]}|{r['seconds']:.3f}|{r['mpix_per_s']:.1f}|{rss:.0f}|{note}|{wall:.3f}")
PY
  rm -f "$work/remap_out.chip"
}
vips_row() {  # label threads in out index
  local label="$1" threads="$2"
  VIPS_CONCURRENCY="$threads" /usr/bin/time -v -o "$work/time.txt" \
    vips mapim "$3" "$4" "$5" --interpolate bilinear
  local secs; secs=$(wall_of "$work/time.txt")
  python3 -c "s=$secs; print(f'$label|$threads|-|{s:.3f}|{$mpix / s if s > 0 else 0:.1f}|{$(rss_of "$work/time.txt"):.0f}|process wall, file to file|{s:.3f}')" >> "$rows"
  rm -f "$4"
}

for t in 1 2; do bench_row "opencv (memory)" "$t" 256M --impl opencv; done
for t in 1 2; do bench_row "tessera (memory)" "$t" 256M --impl tessera; done
bench_row "tessera --files" 1 128M --impl tessera --files
bench_row "tessera --files" 2 128M --impl tessera --files
bench_row "tessera --files" 2 32M --impl tessera --files
vips_row "vips mapim (tif)" 2 "$work/src.tif" "$work/out.tif" "$work/map.tif"
vips_row "vips mapim (.v)" 2 "$work/src.v" "$work/out.v" "$work/map.v"

/usr/bin/time -v -o "$work/time.txt" "$bin" --version > /dev/null
baseline_rss=$(rss_of "$work/time.txt")

python3 - "$rows" "$size" <<'PY'
import sys
rows = [l.rstrip("\n").split("|") for l in open(sys.argv[1])]
print(f"remap {sys.argv[2]} x {sys.argv[2]} float32, rotation+shear, bilinear")
print(f"{'implementation':<20} {'thr':>3} {'budget':>6} {'seconds':>8} {'Mpix/s':>8} {'peakRSS MB':>10}  note")
for r in rows:
    print(f"{r[0]:<20} {r[1]:>3} {r[2]:>6} {r[3]:>8} {r[4]:>8} {r[5]:>10}  {r[6]}")
def find(label, thr, budget=None, wall=False):
    for r in rows:
        if r[0] == label and r[1] == thr and (budget is None or r[2] == budget):
            return float(r[7] if wall else r[3])
cv2, ts2 = find("opencv (memory)", "2"), find("tessera (memory)", "2")
f128, f32 = find("tessera --files", "2", "128M"), find("tessera --files", "2", "32M")
vt, vv = find("vips mapim (tif)", "2"), find("vips mapim (.v)", "2")
print(f"kernel, 2 threads: tessera / opencv throughput = {cv2 / ts2:.2f}")
w128, w32 = find("tessera --files", "2", "128M", True), find("tessera --files", "2", "32M", True)
print(f"file to file, 2 threads, 128M: vips(tif) / tessera = {vt / f128:.2f}, vips(.v) / tessera = {vv / f128:.2f}"
      f" (job time); {vt / w128:.2f} and {vv / w128:.2f} (process wall, start-up included)")
print(f"file to file, 2 threads, 32M:  vips(tif) / tessera = {vt / f32:.2f}, vips(.v) / tessera = {vv / f32:.2f}"
      f" (job time); {vt / w32:.2f} and {vv / w32:.2f} (process wall)")
print("peak RSS includes the shared libraries' resident pages: `tessera --version` alone measures "
      "the baseline (see below)")
PY
echo "baseline peak RSS of the tessera process (tessera --version): ${baseline_rss} MB"
