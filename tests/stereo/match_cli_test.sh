#!/usr/bin/env bash
# tessera match on the Middlebury Cones pair (tests/data/middlebury-cones)
# with each of our matchers: --algo mgm runs MGM (its summary says so, its
# map differs from SGM's and scores as the library test does: bad-2 with
# holes as errors within a band around 4 %), writes the right-view
# disparity too, and refuses a path count MGM does not have.
#   match_cli_test.sh TESSERA_BINARY TEST_DATA_DIR
source "$(dirname "${BASH_SOURCE[0]}")/../common/cli_test.sh"
cones="$(cd "$2" && pwd)/middlebury-cones"
cli_test_init match-cli "$1"
[ -f "$cones/left.png" ] || fail "no Middlebury Cones under $cones (see tests/data/README.md)"

for algo in sgm mgm; do
  "$bin" match "$cones/left.png" "$cones/right.png" "d_$algo.tif" --algo "$algo" --dmin -64 --dmax 0 \
    --right "r_$algo.tif" --threads 2 > "out_$algo.txt" 2> err.txt || fail "match --algo $algo: $(cat err.txt)"
  grep -q "^$algo " "out_$algo.txt" || fail "match --algo $algo summary: $(cat "out_$algo.txt")"
  [ -f "r_$algo.tif" ] || fail "match --algo $algo wrote no right-view disparity"
done
# Raw float32 copies (GDAL's ENVI driver) for a plain Python reader.
for f in d_sgm.tif d_mgm.tif "$cones/disp_left.tif" "$cones/occlusion.png"; do
  gdal_translate -q -of ENVI -ot Float32 "$f" "$(basename "${f%.*}").f32"
done
python3 - d_sgm.f32 d_mgm.f32 disp_left.f32 occlusion.f32 <<'PY' || fail "the MGM disparity of Cones"
import struct, sys
def band(path):
    raw = open(path, "rb").read()
    return struct.unpack("<%df" % (len(raw) // 4), raw)
sgm, mgm, truth, visible = (band(p) for p in sys.argv[1:5])
assert len(sgm) == len(mgm) == len(truth) == len(visible) == 450 * 375
assert sgm != mgm, "mgm gave sgm's map"
n = bad2 = valid = 0
for d, t, v in zip(mgm, truth, visible):
    if not (t > 0) or v == 0:
        continue
    n += 1
    if d != d:  # a hole is an error
        bad2 += 1
        continue
    valid += 1
    bad2 += abs(d + t) > 2  # truth D = -d
bad2, density = 100.0 * bad2 / n, 100.0 * valid / n
# sgm_middlebury_test measures 3.96 % and 98.4 % on a whole-image run; the
# CLI runs 500-pixel tiles with a 24-pixel halo (a few paths truncated):
# measured 4.01 % and 98.4 %.
assert 3.5 < bad2 < 4.5 and 97.8 < density < 99.0, (bad2, density)
PY
if "$bin" match "$cones/left.png" "$cones/right.png" d4.tif --algo mgm --paths 4 --dmin -64 --dmax 0 2> err.txt; then
  fail "match --algo mgm --paths 4 exited 0"
fi
grep -q "must be 8 with aggregation = mgm" err.txt || fail "mgm --paths 4: $(cat err.txt)"
echo "match cli: ok"
