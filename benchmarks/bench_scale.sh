#!/usr/bin/env bash
# Scale-out (issue 18): one synthetic AOI of IMAGES images of SIZE x SIZE
# (default 6 images of 1000^2: 14-15 pairs), `tessera run` from scratch four
# ways, each under /usr/bin/time -v, in the same folder one after another
# (so that their files can be compared byte for byte):
#   1 process x 1 thread     the baseline for ranks;
#   mpirun -np 1 x 1 thread  the same work through MPI (claims, barriers,
#                            pair-major order): the MPI overhead;
#   mpirun -np 2 x 1 thread  two ranks;
#   1 process x 2 threads    the other use of two cores.
# Prints per run: wall time, the wall time of the per-pair groups (rectify +
# match + dsm, and truth: from the first start to the last done over every
# rank's log, 1 s resolution) and pairs per second in them, peak RSS (the
# largest process: /usr/bin/time -v reports the largest child of mpirun);
# and checks that every run wrote the files of the first (compare_runs.py).
#   benchmarks/bench_scale.sh [BUILD_DIR] [SIZE] [IMAGES] [MEMORY]
set -euo pipefail
build="${1:-build}"
size="${2:-1000}"
images="${3:-6}"
memory="${4:-512M}"
source "$(dirname "$0")/common.sh"
bench_init "$build"
bench_machine
bin="$(cd "$build" && pwd)/bin/tessera"
here="$(cd "$(dirname "$0")/.." && pwd)"
mpi=(mpirun --allow-run-as-root --oversubscribe)

"$bin" synth --out "$work/aoi" --size "$size" --images "$images" --seed 5 --no-bias --threads 2 > /dev/null

measure() {  # measure LABEL THREADS [LAUNCHER...]: a run from scratch in $work/run
  local label="$1" threads="$2"
  shift 2
  rm -rf "$work/run"
  /usr/bin/time -v -o "$work/time.txt" "$@" "$bin" run "$work/aoi/aoi.json" --out "$work/run" --memory "$memory" \
    --threads "$threads" --quiet \
    > "$work/out.txt" 2> "$work/err.txt" || { tail -5 "$work/err.txt" >&2; exit 1; }
  python3 - "$work/run" "$label" $(time_figures "$work/time.txt") >> "$work/rows.txt" <<'PY'
import glob, json, os, sys
from datetime import datetime
run, label, wall, rss = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
events = []
for f in [os.path.join(run, "log.jsonl")] + glob.glob(os.path.join(run, "logs", "*.jsonl")):
    events += [json.loads(l) for l in open(f)]
def span(stages):
    t = [datetime.strptime(e["time"], "%Y-%m-%dT%H:%M:%SZ").timestamp() for e in events
         if e.get("stage") in stages and e["event"] in ("start", "done")]
    return max(t) - min(t)
pairs = len(json.load(open(os.path.join(run, "pairs.json")))["pairs"])
p, t = span({"rectify", "match", "dsm"}), span({"truth"})
print(f"{label:26s} {wall:7.1f} s  pairs {p:6.0f} s = {pairs / p:.3f} pairs/s  truth {t:5.0f} s = {pairs / t:.3f} pairs/s"
      f"  peak RSS {rss:5.0f} MiB")
PY
  [ "$label" = first ] || python3 "$here/tests/common/compare_runs.py" "$work/first" "$work/run" > /dev/null ||
    { echo "$label wrote other files than the first run" >&2; exit 1; }
  [ "$label" = first ] && mv "$work/run" "$work/first" || true
}

measure first 2  # warms the page cache; the reference files
measure "1 process x 1 thread" 1
measure "mpirun -np 1 x 1 thread" 1 "${mpi[@]}" -np 1
measure "mpirun -np 2 x 1 thread" 1 "${mpi[@]}" -np 2
measure "1 process x 2 threads" 2
echo "# tessera run, ${size}^2 AOI, $images images, --memory $memory; $cpu, $simd path; every run the same files"
cat "$work/rows.txt"
