#!/usr/bin/env bash
# Faults a user's machine inflicts, tried on a built tree (issue 19):
#  1. kill -9 at random moments of a multi-stage `tessera run`: KILLS trials,
#     each a fresh run killed at a uniformly drawn point of the uninterrupted
#     run's wall time, resumed and killed again at a point of what was left,
#     resumed to the end: the files must equal the uninterrupted run's, byte
#     for byte (timings aside: tests/common/compare_runs.py);
#  2. a disk that fills during GeoTIFF export: `tessera convert` and
#     `tessera remap` writing into a 1 MiB tmpfs (as root; elsewhere a file
#     size limit, ulimit -f, which fails the same writes with EFBIG): each
#     must fail with a message saying so, leave no output and no temporary;
#  3. a budget of one tile: remap at the smallest --memory its plan accepts
#     gives the same file as at 512M, and a budget below it is refused with
#     a message naming the amount needed.
# Prints one line per case and a summary; exit 1 when any case fails.
#   benchmarks/fault.sh [BUILD_DIR] [SIZE]      (default 256: 4 images, 6 pairs)
# Environment: KILLS (trials, default 8), FAULT_SEED (default 1), THREADS (default 2).
set -euo pipefail
source "$(dirname "$0")/common.sh"
bench_init "$@"
here="$(cd "$(dirname "$0")/.." && pwd)"
bin="$(realpath "$bin")"
size="${sizes[0]:-256}"
kills="${KILLS:-8}"
threads="${THREADS:-2}"
RANDOM="${FAULT_SEED:-1}"
bench_machine
cd "$work"
failures=0
report() {  # OK|FAIL CASE DETAIL
  printf '%-4s %-44s %s\n' "$1" "$2" "$3"
  [ "$1" = OK ] || failures=$((failures + 1))
}
echo "# fault cases; $cpu, $simd path, $threads threads"

# --- 1. kill -9 at random points, resumed ----------------------------------
"$bin" synth --out aoi --size "$size" --images 4 --seed 7 --threads "$threads" > /dev/null
start=$(date +%s.%N)
"$bin" run aoi/aoi.json --out run --threads "$threads" --quiet > /dev/null
wall=$(python3 -c "import sys; print(float(sys.argv[2]) - float(sys.argv[1]))" "$start" "$(date +%s.%N)")
mv run reference
# Starts a run in run/, SIGKILLs it after SECONDS; prints where it was.
kill_after() {
  local logged pid where="it had ended"
  logged=$( (wc -l < run/log.jsonl) 2> /dev/null || echo 0)  # earlier runs' lines
  "$bin" run aoi/aoi.json --out run --threads "$threads" --quiet > /dev/null 2>&1 &
  pid=$!
  sleep "$1"
  if kill -9 "$pid" 2>/dev/null; then
    where=$(tail -n +"$((logged + 1))" run/log.jsonl 2>/dev/null | python3 -c '
import json, sys
last = "before the first stage"
for line in sys.stdin:
    try: e = json.loads(line)
    except ValueError: continue  # a line cut by the kill
    if e.get("event") == "start": last = e["stage"] + (" " + e["item"] if e.get("item") else "")
print(last)')
  fi
  wait "$pid" 2>/dev/null || true
  echo "$where"
}
uniform() {  # MAX R: R (a draw of $RANDOM, made by the caller: a subshell's
  # draws do not advance the caller's sequence) scaled to [0, MAX) s
  python3 -c "import sys; print(round(max(float(sys.argv[1]), 0) * int(sys.argv[2]) / 32768, 2))" "$1" "$2"
}
# Each trial: a fresh run killed at t1, its resumption killed at t2 (within
# what was left of the uninterrupted run's time), resumed again to the end.
for i in $(seq "$kills"); do
  rm -rf run
  r1=$RANDOM r2=$RANDOM
  t1=$(uniform "$wall" "$r1")
  first=$(kill_after "$t1")
  t2=$(uniform "$(python3 -c "import sys; print(float(sys.argv[1]) - float(sys.argv[2]))" "$wall" "$t1")" "$r2")
  second=$(kill_after "$t2")
  "$bin" run aoi/aoi.json --out run --threads "$threads" --quiet > resumed.json
  redone=$(python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); print(j["ran"], "redone,", j["skipped"], "skipped")' resumed.json)
  if diff_out=$(python3 "$here/tests/common/compare_runs.py" reference run); then
    report OK "kill -9 at ${t1} s ($first), at ${t2} s ($second)" "$diff_out; last rerun: $redone"
  else
    report FAIL "kill -9 at ${t1} s ($first), at ${t2} s ($second)" "$(echo "$diff_out" | head -3 | tr '\n' ' ')"
  fi
done

# --- 2. a disk that fills during GeoTIFF export -----------------------------
"$bin" synth --out big --size 1500 --images 2 --no-points --threads "$threads" > /dev/null
src=big/images/synth_01.tif
mkdir full
limit=""
if [ "$(id -u)" -eq 0 ] && mount -t tmpfs -o size=1m tessera-fault "$work/full" 2> /dev/null; then
  trap 'umount "$work/full" 2>/dev/null; rm -rf "$work"' EXIT
  how="a 1 MiB tmpfs"
else
  limit=1024  # blocks of 1 KiB
  how="ulimit -f 1024"
fi
disk_full() {  # CASE COMMAND...: the command's output goes to full/
  local name="$1" status=0
  shift
  ( trap '' XFSZ; [ -z "$limit" ] || ulimit -f "$limit"; exec "$bin" "$@" ) > out.txt 2> err.txt || status=$?
  local left
  left=$(find full -type f | tr '\n' ' ')  # an empty folder is not an output
  if [ "$status" -eq 1 ] && [ -z "$left" ] && grep -qiE "no space|disk full|too large|write" err.txt; then
    report OK "$name ($how)" "exit 1: $(head -1 err.txt | cut -c1-140)"
  else
    report FAIL "$name ($how)" "exit $status, left '${left}': $(head -2 err.txt | tr '\n' ' ' | cut -c1-200)"
  fi
  rm -rf full/* full/.[!.]* 2> /dev/null || true
}
disk_full "convert to GeoTIFF on a full disk" convert "$src" full/out.tif --compression none --threads "$threads"
"$bin" synth --out pair --size 1500 --images 2 --no-points --threads "$threads" > /dev/null
read -r hmin hmax < <(python3 -c 'import json,sys; h=json.load(open(sys.argv[1]))["height_range_m"]; print(h[0], h[1])' pair/aoi.json)
"$bin" rectify pair/images/synth_01.tif pair/images/synth_02.tif --out rect --height-range "$hmin" "$hmax" --threads "$threads" > /dev/null
disk_full "remap to GeoTIFF on a full disk" remap pair/images/synth_01.tif rect/ref_map.tif full/out.tif --threads "$threads"
disk_full "rectify into a full disk" rectify pair/images/synth_01.tif pair/images/synth_02.tif --out full/rect \
  --height-range "$hmin" "$hmax" --threads "$threads"

# --- 3. a budget of one tile ------------------------------------------------
"$bin" remap pair/images/synth_01.tif rect/ref_map.tif wide.tif --memory 512M --threads "$threads" > /dev/null
low=""
for mib in 1 2 3 4 6 8 12 16 24 32 48 64; do
  if "$bin" remap pair/images/synth_01.tif rect/ref_map.tif tight.tif --memory "${mib}M" --threads "$threads" > /dev/null 2> tight.err; then
    low=$mib
    break
  fi
  last_refusal="$(head -1 tight.err)"
done
if [ -z "$low" ]; then
  report FAIL "remap at the smallest budget" "refused up to 64M: $last_refusal"
elif cmp -s wide.tif tight.tif; then
  report OK "remap at ${low}M (the smallest accepted) = at 512M" "below it: ${last_refusal:-(1M accepted)}"
else
  report FAIL "remap at ${low}M (the smallest accepted) = at 512M" "the files differ"
fi
if [ -n "${last_refusal:-}" ] && ! grep -qE "[0-9]+(\.[0-9]+)? ?(MiB|KiB|bytes|M)" <<< "$last_refusal"; then
  report FAIL "a budget below one tile" "the refusal names no amount: $last_refusal"
fi

echo "fault: $failures failure(s)"
[ "$failures" -eq 0 ]
