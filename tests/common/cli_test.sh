# What the command-line tests share, sourced as
#   source "$(dirname "${BASH_SOURCE[0]}")/<...>/common/cli_test.sh"; cli_test_init TAG "$@"
# cli_test_init TAG TESSERA_BINARY: strict mode, bin (the tessera command),
# a fresh work folder (removed on exit, with any background job of the test
# killed first) as the current folder; fail MESSAGE exits 1 with FAIL: MESSAGE.
set -euo pipefail
# The folder of this file and its helpers (compare_runs.py), absolute: the
# tests change folder.
test_common="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
fail() { echo "FAIL: $*" >&2; exit 1; }
cli_test_init() {
  local tag="$1"
  bin="$2"
  [ -x "$bin" ] || fail "no tessera command at '$bin'"
  work="$(mktemp -d "${TMPDIR:-/tmp}/tessera-$tag.XXXXXX")"
  trap 'kill -9 $(jobs -p) 2>/dev/null || true; rm -rf "$work"' EXIT
  cd "$work"
}
