#!/usr/bin/env bash
# Rectification benchmark: a synthetic
# SIZE x SIZE pair (jittered pushbroom cameras, fitted RPCs) rendered once by
# `tessera demo`, then `tessera rectify` on it alone under --memory and 2
# threads, in its own process under /usr/bin/time -v. Prints the time per
# stage (from rect_eval.json) and the peak RSS.
#   benchmarks/bench_rectify.sh [BUILD_DIR] [SIZE] [MEMORY]
set -euo pipefail
build="${1:-build}"
size="${2:-5000}"
memory="${3:-512M}"
bin="$build/bin/tessera"
work="${TESSERA_BENCH_DIR:-$(mktemp -d "${TMPDIR:-/tmp}/tessera-rectify.XXXXXX")}"
if [ ! -f "$work/scene/images/sec.tif" ]; then
  echo "rendering a $size x $size pair into $work/scene (once) ..."
  "$bin" demo --out "$work/scene" --size "$size" --memory "$memory" >/dev/null
fi
range=$(python3 -c "import json; s=json.load(open('$work/scene/summary.json')); print(*s['height_range_m'])")
/usr/bin/time -v -o "$work/time.txt" "$bin" rectify "$work/scene/images/ref.tif" "$work/scene/images/sec.tif" \
  --out "$work/rect" --height-range $range --memory "$memory" --threads 2
python3 - "$work" <<'PY'
import json, re, sys
work = sys.argv[1]
s = json.load(open(f"{work}/rect/rect_eval.json"))["summary"]
t = open(f"{work}/time.txt").read()
rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1)) / 1024
wall = re.search(r"Elapsed \(wall clock\) time .*: (.*)", t).group(1)
print(f"{'stage':<14}{'seconds':>9}")
for k in ["plan", "maps", "inverse_maps", "resample", "evaluation", "total"]:
    print(f"{k:<14}{s['seconds'][k]:>9.2f}")
print(f"rectified {s['rectified_width']} x {s['rectified_height']}, {s['tiles']} tiles, "
      f"row error mean {s['evaluation']['rectification_error_px']['mean']:.3f} px; "
      f"process wall {wall}, peak RSS {rss:.0f} MiB")
PY
