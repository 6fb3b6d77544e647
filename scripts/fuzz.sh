#!/usr/bin/env bash
# The libFuzzer targets of fuzz/ (fuzz/README.md): built with clang, ASan and
# UBSan in build-fuzz/, then each run for SECONDS from its seeds.
#   scripts/fuzz.sh [SECONDS] [TARGET...]     (default 60 s each, every target)
# FUZZ_RUNS=N: N inputs per target from seed 1 instead (the same inputs every
# time, whatever the machine's speed: what the test command runs).
# New inputs go to build-fuzz/corpus/<target>/, never into fuzz/corpus/.
# Exit 0 when no target found anything. A finding is saved as
# build-fuzz/findings/<target>/crash-* (or leak-*, timeout-*, oom-*); once
# fixed, copy it into fuzz/corpus/<target>/, where the replay tests of the
# ordinary build keep checking it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
seconds="${1:-60}"
shift || true
targets=("$@")
[ "${#targets[@]}" -gt 0 ] || targets=(imd rpc_metadata rpc_xml chip_header tile_store aoi_polygon pipeline_config keypoint_grid)
jobs="$(nproc 2>/dev/null || echo 2)"

mkdir -p build-fuzz
log=build-fuzz/build.log
echo "building ${targets[*]} with clang, ASan and UBSan in build-fuzz/ ..." >&2
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTESSERA_FUZZ=ON \
  -DTESSERA_BUILD_TESTS=OFF -DTESSERA_BUILD_BENCHMARKS=OFF > "$log" 2>&1 || { tail -20 "$log" >&2; exit 1; }
cmake --build build-fuzz -j "$jobs" --target $(printf '%s_fuzz ' "${targets[@]}") >> "$log" 2>&1 ||
  { grep -m5 -A3 "error" "$log" >&2; exit 1; }

export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1" UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export LSAN_OPTIONS="suppressions=$PWD/cmake/lsan.supp"
failed=()
for t in "${targets[@]}"; do
  mkdir -p "build-fuzz/corpus/$t" "build-fuzz/findings/$t"
  echo "fuzzing $t ..." >&2
  if [ -n "${FUZZ_RUNS:-}" ]; then
    budget=(-runs="$FUZZ_RUNS" -seed=1)
    rm -rf "build-fuzz/runs-corpus/$t" && mkdir -p "build-fuzz/runs-corpus/$t"
    corpus=("build-fuzz/runs-corpus/$t")  # emptied first: the same run every time
  else
    budget=(-max_total_time="$seconds")
    corpus=("build-fuzz/corpus/$t")
  fi
  if ! "build-fuzz/bin/${t}_fuzz" "${corpus[@]}" "fuzz/corpus/$t" "${budget[@]}" \
       -artifact_prefix="build-fuzz/findings/$t/" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
       -print_final_stats=1 > "build-fuzz/findings/$t.log" 2>&1; then
    failed+=("$t")
    grep -m3 -E "ERROR|SUMMARY|Test unit written" "build-fuzz/findings/$t.log" >&2 || tail -5 "build-fuzz/findings/$t.log" >&2
  fi
  grep -E "stat::number_of_executed_units|cov:" "build-fuzz/findings/$t.log" | tail -1 >&2 || true
done
if [ "${#failed[@]}" -gt 0 ]; then
  echo "fuzz: findings in ${failed[*]} (build-fuzz/findings/)" >&2
  exit 1
fi
each="$seconds s"
[ -n "${FUZZ_RUNS:-}" ] && each="$FUZZ_RUNS inputs"
echo "fuzz: ${#targets[@]} targets, $each each, no finding"
