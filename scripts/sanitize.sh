#!/usr/bin/env bash
# The test suite under the sanitizers (issue 19), on the presets of
# CMakePresets.json:
#   scripts/sanitize.sh address [CTEST_ARGS...]   the asan preset (ASan + UBSan,
#       RelWithDebInfo) in build-asan/: every library and test, then ctest
#   scripts/sanitize.sh thread [CTEST_ARGS...]    the tsan preset (TSan) in
#       build-tsan/: the engine alone (core-only) and its tests, against a
#       oneTBB built with TSan (below)
# Extra arguments go to ctest (e.g. -E 'sgm_middlebury'). Any sanitizer
# report fails the test it happens in (halt_on_error; suppressions in
# cmake/lsan.supp and cmake/tsan.supp, each with its reason).
#
# Why TSan needs its own oneTBB: Debian's libtbb.so is not instrumented, so
# TSan cannot see the happens-before edges of TBB's task spawning, stealing
# and wait_for_all, and reports TBB's own task objects as races (tens of
# reports per run of the engine's tests, every one inside TBB's handoffs).
# The script fetches the source of the very oneTBB version installed
# (apt-get source, with private package lists: the machine's apt
# configuration is not touched), builds it with TBB_SANITIZE=thread once
# into build-tsan-tbb/ (about 1.5 minutes on 2 cores), and points the tsan
# preset at it. TESSERA_DEBIAN_MIRROR (default http://deb.debian.org) names
# the mirror; when the source cannot be fetched the step warns and is
# skipped (exit 0): only a sanitizer report or a failing test fails it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
kind="${1:-}"
shift || true
case "$kind" in
  address) preset=asan ;;
  thread) preset=tsan ;;
  *) echo "usage: scripts/sanitize.sh address|thread [CTEST_ARGS...]" >&2; exit 2 ;;
esac
jobs="$(nproc 2>/dev/null || echo 2)"
log="$(mktemp "${TMPDIR:-/tmp}/tessera-sanitize.XXXXXX")"
trap 'rm -f "$log"' EXIT
show_log() { grep -m5 -B2 -A5 -E "error|Error|E:" "$log" >&2 || tail -30 "$log" >&2; }

# oneTBB with ThreadSanitizer, the installed version, in build-tsan-tbb/.
instrumented_tbb() {
  local dir="$PWD/build-tsan-tbb" version upstream
  version="$(dpkg-query -W -f='${Version}' libtbb-dev)"
  upstream="${version%%-*}"
  if [ -f "$dir/prefix/lib/cmake/TBB/TBBConfig.cmake" ] && [ "$(cat "$dir/version" 2>/dev/null)" = "$version" ]; then
    return 0
  fi
  echo "building oneTBB $version with ThreadSanitizer (build-tsan-tbb/) ..." >&2
  rm -rf "$dir" && mkdir -p "$dir/lists/partial" "$dir/cache/archives/partial"
  local mirror="${TESSERA_DEBIAN_MIRROR:-http://deb.debian.org}"
  printf 'Types: deb-src\nURIs: %s/debian\nSuites: bookworm bookworm-updates\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n\nTypes: deb-src\nURIs: %s/debian-security\nSuites: bookworm-security\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' "$mirror" "$mirror" > "$dir/src.sources"
  local apt=(apt-get -qq -o Dir::Etc::SourceList="$dir/src.sources" -o Dir::Etc::SourceParts=/dev/null
             -o Dir::State::Lists="$dir/lists" -o Dir::Cache="$dir/cache" -o APT::Sandbox::User=root)
  if ! { "${apt[@]}" update && (cd "$dir" && "${apt[@]}" source --download-only "onetbb=$version") &&
         compgen -G "$dir/onetbb_$upstream.orig.tar.*" > /dev/null; } > "$log" 2>&1; then
    show_log
    return 1
  fi
  tar -xf "$dir"/onetbb_"$upstream".orig.tar.* -C "$dir"
  if ! { cmake -S "$dir/oneTBB-$upstream" -B "$dir/build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTBB_SANITIZE=thread \
           -DTBB_TEST=OFF -DTBBMALLOC_BUILD=OFF -DTBB_STRICT=OFF -DCMAKE_INSTALL_PREFIX="$dir/prefix" &&
         cmake --build "$dir/build" -j "$jobs" && cmake --install "$dir/build"; } > "$log" 2>&1; then
    show_log
    exit 1
  fi
  echo "$version" > "$dir/version"
}

configure=(cmake --preset "$preset")
if [ "$preset" = tsan ]; then
  # Without the source (no network, no mirror) there is nothing TSan can
  # check: say so loudly and stop without failing the caller.
  if ! instrumented_tbb; then
    echo "sanitize: WARNING: the ThreadSanitizer step did not run: the oneTBB source could not be fetched" \
         "(no network? set TESSERA_DEBIAN_MIRROR to a Debian mirror)" >&2
    exit 0
  fi
  configure+=(-DTBB_DIR="$PWD/build-tsan-tbb/prefix/lib/cmake/TBB")
fi
echo "building the $preset preset (build-$preset/) ..." >&2
if ! { "${configure[@]}" && cmake --build --preset "$preset" -j "$jobs"; } > "$log" 2>&1; then
  show_log
  exit 1
fi
ctest --preset "$preset" -j "$jobs" "$@"
