#!/usr/bin/env bash
# Work shared across pairs (issue 17): an AOI of IMAGES synthetic images
# (default 10, so 45 pairs) of SIZE x SIZE pixels, rectified pair by pair
# two ways, each its own process under /usr/bin/time -v, 2 threads, --memory:
#   shared:       `tessera run --to rectify`: every image's keypoints once
#                 (the keypoints stage), then the adjustment's tie points and
#                 every pair's rectification from them;
#   independent:  the same work as separate commands: `tessera adjust`
#                 (detects its keypoints itself) and one `tessera rectify`
#                 per pair (SIFT detected per tile, per pair).
# The pair selection is opened up (any angle) so that every pair is
# rectified. Prints the total and per-pair times of both, their ratio, the
# mean rectification error of both, and the peak RSS.
#   benchmarks/bench_shared.sh [BUILD_DIR] [SIZE] [IMAGES] [MEMORY]
set -euo pipefail
build="${1:-build}"
size="${2:-1000}"
images="${3:-10}"
memory="${4:-512M}"
source "$(dirname "$0")/common.sh"
bench_init "$build"
bench_machine
bin="$(cd "$build" && pwd)/bin/tessera"

"$bin" synth --out "$work/aoi" --size "$size" --images "$images" --seed 3 --no-points --no-bias --threads 2 > /dev/null
python3 - "$work/aoi/aoi.json" "$work/shared.json" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
c["pairs"] = {"off_nadir_max_deg": 89, "intersection_min_deg": 0.01, "intersection_max_deg": 89}
json.dump(c, open(sys.argv[2], "w"), indent=1)
PY
cp "$work/shared.json" "$work/aoi/shared.json"

timed() {  # timed LABEL COMMAND...: runs it, appends "LABEL seconds rss_kib"
  local label="$1"
  shift
  /usr/bin/time -v -o "$work/time.txt" "$@" > /dev/null
  python3 - "$work/time.txt" "$label" >> "$work/times.txt" <<'PY'
import re, sys
t = open(sys.argv[1]).read()
w = re.search(r"Elapsed \(wall clock\) time .*: (.*)", t).group(1).split(":")
s = sum(float(x) * 60 ** i for i, x in enumerate(reversed(w)))
rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1))
print(sys.argv[2], s, rss)
PY
}
: > "$work/times.txt"

timed shared "$bin" run "$work/aoi/shared.json" --out "$work/run" --to rectify --threads 2 --memory "$memory" --quiet
range=$(python3 -c "import json; print(*json.load(open('$work/aoi/aoi.json'))['height_range_m'])")
timed adjust "$bin" adjust "$work"/aoi/images/*.tif --out "$work/adjust" --height-range $range --threads 2 --memory "$memory"
python3 -c "
import json
for p in json.load(open('$work/run/pairs.json'))['pairs']: print(p['id'], p['reference'], p['secondary'])
" > "$work/pairs.txt"
while read -r id ref sec; do
  timed "rectify:$id" "$bin" rectify "$work/aoi/images/$ref.tif" "$work/aoi/images/$sec.tif" --out "$work/indep/$id" \
    --height-range $range --threads 2 --memory "$memory"
done < "$work/pairs.txt"

python3 - "$work" "$cpu" "$simd" <<'PY'
import glob, json, sys
work, cpu, simd = sys.argv[1:4]
rows = [l.split() for l in open(f"{work}/times.txt")]
t = {r[0]: (float(r[1]), int(r[2]) / 1024) for r in rows}
stages = {}
for m in glob.glob(f"{work}/run/manifests/*.json"):
    j = json.load(open(m))
    stage = j["stage"].split("@")[0]
    stages.setdefault(stage, [0.0, 0])
    stages[stage][0] += j["seconds"]
    stages[stage][1] += 1
pairs = [l.split()[0] for l in open(f"{work}/pairs.txt")]
indep_rect = sum(t[f"rectify:{p}"][0] for p in pairs)
def err(path):
    return json.load(open(path))["summary"]["evaluation"]["rectification_error_px"]["mean"]
shared_err = sum(err(f"{work}/run/pairs/{p}/rect/rect_eval.json") for p in pairs) / len(pairs)
indep_err = sum(err(f"{work}/indep/{p}/rect_eval.json") for p in pairs) / len(pairs)
n = len(pairs)
shared_total = t["shared"][0]
indep_total = t["adjust"][0] + indep_rect
print(f"machine: {cpu}, SIMD path {simd}, 2 threads")
print(f"{n} pairs of {len(glob.glob(work + '/aoi/images/*.tif'))} images")
print(f"shared (tessera run --to rectify): {shared_total:.1f} s wall, peak RSS {t['shared'][1]:.0f} MiB")
for k in ["keypoints", "adjust", "pairs", "rectify"]:
    if k in stages:
        print(f"  {k:<10} {stages[k][0]:8.1f} s over {stages[k][1]} items")
print(f"  rectify per pair {stages['rectify'][0] / n:.2f} s; mean row error {shared_err:.4f} px")
print(f"independent: {indep_total:.1f} s (adjust {t['adjust'][0]:.1f} s, peak RSS {t['adjust'][1]:.0f} MiB; "
      f"rectify {indep_rect:.1f} s, {indep_rect / n:.2f} s per pair, peak RSS "
      f"{max(t[f'rectify:{p}'][1] for p in pairs):.0f} MiB); mean row error {indep_err:.4f} px")
print(f"ratio independent / shared: total {indep_total / shared_total:.2f}, "
      f"rectify per pair {indep_rect / stages['rectify'][0]:.2f}")
PY
