#!/usr/bin/env bash
# `tessera rpc project|localize|triangulate|angles` on the real Pleiades pair:
# project -> localize round trip (1e-9 deg), triangulation of a projected
# point back to its height (1 mm), the angles JSON, and the error paths
# (malformed line: non-zero exit naming the line; a point that cannot be
# localized, here a NaN coordinate, prints nan and the command exits non-zero).
# A missing image fails the test with its name (never a skip).
#   rpc_cli_test.sh TESSERA_BINARY TEST_DATA_DIR   (TEST_DATA_DIR: the repository's tests/data)
set -euo pipefail
bin="$1"
img1="$2/pleiades-reunion-pair/img_01.tif"
img2="$2/pleiades-reunion-pair/img_02.tif"
fail() { echo "FAIL: $*" >&2; exit 1; }
for img in "$img1" "$img2"; do
  [ -f "$img" ] || fail "test data missing: $img (the repository ships it under tests/data/; see tests/data/README.md)"
done

ground=$'55.71 -21.23 2300\n# a comment\n\n55.712 -21.228 2250.5'
xy=$(printf '%s\n' "$ground" | "$bin" rpc project "$img1")
[ "$(printf '%s\n' "$xy" | wc -l)" -eq 2 ] || fail "project printed: $xy"
back=$(printf '%s\n' "$xy" | awk 'NR==1{print $1, $2, 2300} NR==2{print $1, $2, 2250.5}' | "$bin" rpc localize "$img1")
paste <(printf '%s\n' "55.71 -21.23" "55.712 -21.228") <(printf '%s\n' "$back") | awk '
  { d1 = $1 - $3; d2 = $2 - $4; if (d1 < 0) d1 = -d1; if (d2 < 0) d2 = -d2;
    if (d1 > 1e-9 || d2 > 1e-9) { print "round trip off by " d1 ", " d2 " deg"; exit 1 } }' || fail "localize round trip"

# Triangulation: the same ground point projected into both images.
p1=$(echo "55.711 -21.229 2312.25" | "$bin" rpc project "$img1")
p2=$(echo "55.711 -21.229 2312.25" | "$bin" rpc project "$img2")
tri=$(echo "$p1 $p2" | "$bin" rpc triangulate "$img1" "$img2")
echo "$tri" | awk '{ d = $3 - 2312.25; if (d < 0) d = -d; if (d > 1e-3) { print "height off by " d; exit 1 } }' \
  || fail "triangulate: $tri"

angles=$("$bin" rpc angles "$img1" "$img2")
echo "$angles" | python3 -c '
import json, sys
a = json.load(sys.stdin)
assert len(a["images"]) == 2, a
for i in a["images"]:
    assert 0 <= i["azimuth_deg"] < 360 and 0 < i["elevation_deg"] <= 90, i
assert 0 < a["intersection_angle_deg"] < 90, a
' || fail "angles: $angles"

# Errors: a malformed line names its number; a far-away point fails and exits non-zero.
if err=$(printf '55.71 -21.23 2300\n55.71 oops 2300\n' | "$bin" rpc project "$img1" 2>&1 >/dev/null); then
  fail "a malformed line was accepted"
fi
echo "$err" | grep -q "line 2" || fail "the error does not name line 2: $err"
if out=$(echo "nan 100 2300" | "$bin" rpc localize "$img1" 2>/dev/null); then
  fail "localizing a NaN image point succeeded: $out"
fi
[ "$out" = "nan nan" ] || fail "a failed localization printed '$out', expected 'nan nan'"
echo "rpc CLI: all checks passed"
