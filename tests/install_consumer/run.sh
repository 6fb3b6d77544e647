#!/usr/bin/env bash
# Installs the build tree into a temporary prefix, then configures, builds and
# runs the outside projects in this folder against it: the core-only one
# (CMakeLists.txt here) and the geometry component one (geometry/).
#   run.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build="$1"
src="$2"
work="$(mktemp -d "${TMPDIR:-/tmp}/tessera-consumer.XXXXXX")"
trap 'rm -rf "$work"' EXIT
cmake --install "$build" --prefix "$work/prefix" >/dev/null
cmake -S "$src" -B "$work/build" -DCMAKE_PREFIX_PATH="$work/prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$work/build" -j 2 >/dev/null
mkdir -p "$work/run"
"$work/build/consumer" "$work/run"
cmake -S "$src/geometry" -B "$work/build-geometry" -DCMAKE_PREFIX_PATH="$work/prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$work/build-geometry" -j 2 >/dev/null
mkdir -p "$work/run-geometry"
"$work/build-geometry/geometry_consumer" "$work/run-geometry"
