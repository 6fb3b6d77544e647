#!/usr/bin/env bash
# Tessera's one entry point for a fresh Debian 12 machine.
#
#   scripts/dev.sh demo [ARGS...]  install missing packages, build, run the main job
#   scripts/dev.sh test            install missing packages, build, run the test suite,
#                                  a short fixed run of the fuzz targets (scripts/fuzz.sh)
#                                  the engine's tests under ThreadSanitizer
#                                  (scripts/sanitize.sh thread) and the test suite
#                                  under ASan + UBSan but its slowest tests
#                                  (scripts/sanitize.sh address)
#   scripts/dev.sh build           install missing packages and build only
#
# Package installation is idempotent and silent when everything is present.
# The build goes to build/ (Release, the `release` preset) and leaves the
# command at build/bin/tessera.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"

packages=(cmake g++ make pkg-config libgdal-dev gdal-bin libeigen3-dev libopencv-dev libceres-dev
          libtbb-dev libboost-dev libzstd-dev libgtest-dev libbenchmark-dev libcli11-dev
          nlohmann-json3-dev libvips-tools python3-gdal time libopenmpi-dev openmpi-bin)
# Only the tests need these: the report of `tessera run` is rendered in
# headless Chromium; the fuzz targets are built with clang and libFuzzer;
# the TSan step unpacks oneTBB's .tar.xz source (scripts/sanitize.sh).
test_packages=(chromium clang libclang-rt-14-dev xz-utils)
# The fuzz targets the test command runs (scripts/fuzz.sh; fuzz/README.md),
# a fixed number of inputs each: the parsers whose libraries build quickly.
# pipeline_config needs the whole tree instrumented: scripts/fuzz.sh runs it.
ci_fuzz_targets=(tile_store chip_header rpc_metadata rpc_xml imd aoi_polygon keypoint_grid)
# The test command runs the suite under ASan + UBSan (scripts/sanitize.sh
# address) less these tests, which take over 40 s each there (4 to 11
# times their release time: whole rectifications, DSMs, adjustments and
# end-to-end CLI runs, the scale-out test's six runs); `scripts/sanitize.sh address` alone runs them all.
asan_ci_skip='^(PairwiseDsm[.](LidarShiftRecoveredByAlignment|FusionOfFourImagesBeatsTheBestPair|MatchesTheTruthOverRoofsAndGround|RealPleiadesPairGivesASeamlessDsm)'
asan_ci_skip+='|Rectify[.](NearlyIndependentOfTheTileSize|SyntheticPushbroomPairIsRectifiedToSubTenthPixel|PerTileHeightsFromADem|RealPleiadesPair)'
asan_ci_skip+='|BundleAdjust[.](RealPleiadesPairRowErrorBelowAFifthOfAPixel|TheSameResultWithOneThreadOrTwo|RecoversTheSyntheticBiasesUpToTheGauge)'
asan_ci_skip+='|Sgm[.]SimdPathsAreBitIdentical|GroundTruth[.](FromTheAlignedLidarItMeetsTheTargets|TruthAndMasksInOnePassAreTheSeparateOnes)'
asan_ci_skip+='|bad_input|stereo_benchmark_cli|stereo_run_cli|stereo_scale_out)$'

install_missing() {  # [EXTRA_PACKAGES...]
  local missing=()
  for p in "${packages[@]}" "$@"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
      missing+=("$p")
    fi
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  echo "tessera: installing missing Debian packages: ${missing[*]}"
  local sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null
}

jobs="$(nproc 2>/dev/null || echo 2)"

build() {  # [TARGET]: everything by default
  cmake --preset release >/dev/null
  cmake --build --preset release -j "$jobs" ${1:+--target "$1"}
}

cmd="${1:-demo}"
shift || true
case "$cmd" in
  build)
    install_missing
    build
    ;;
  demo)
    install_missing
    build tessera  # the command and its plugins only: the test command builds the tests
    exec build/bin/tessera demo "$@"
    ;;
  test)
    install_missing "${test_packages[@]}"
    build
    ctest --preset release -j "$jobs" "$@"
    FUZZ_RUNS=5000 bash scripts/fuzz.sh 0 "${ci_fuzz_targets[@]}"
    bash scripts/sanitize.sh thread
    bash scripts/sanitize.sh address -E "$asan_ci_skip"
    ;;
  *)
    echo "usage: scripts/dev.sh demo|test|build [args]" >&2
    exit 2
    ;;
esac
