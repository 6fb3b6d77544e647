#!/usr/bin/env bash
# Matchers side by side on every Middlebury pair of the shared data folder
# (middlebury-cones, middlebury-2006/*): middlebury_eval prints, per pair and
# matcher, bad-1 and bad-2 with holes as errors, density, MAE and the median
# sub-pixel error on the pixels every matcher gets within 1 px.
#   benchmarks/bench_middlebury.sh [BUILD_DIR] [-- MIDDLEBURY_EVAL_ARGS...]
# e.g. benchmarks/bench_middlebury.sh build -- --matcher sgm --matcher mgm --matcher opencv-hh --matcher "sgm:p1=10"
# Environment: DATA (default: ../shared/data beside the repository, i.e. the
# team's shared data folder).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="build"
if [ $# -gt 0 ] && [ "$1" != "--" ]; then build="$1"; shift; fi
[ $# -gt 0 ] && [ "$1" = "--" ] && shift
data="${DATA:-$here/../../shared/data}"
[ -d "$data" ] || data=/work/shared/data
pairs=()
[ -d "$data/middlebury-cones" ] && pairs+=("$data/middlebury-cones")
for d in "$data"/middlebury-2006/*/; do [ -d "$d" ] && pairs+=("${d%/}"); done
[ ${#pairs[@]} -gt 0 ] || { echo "bench_middlebury.sh: no Middlebury pairs under $data" >&2; exit 1; }
cpu="$(lscpu | awk -F: '/Model name/ {gsub(/^ +/, "", $2); print $2; exit}')"
echo "CPU: $cpu; SGM SIMD path: auto (the best this CPU has); one thread"
"$build/benchmarks/middlebury_eval" "$@" "${pairs[@]}"
