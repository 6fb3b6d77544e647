#!/usr/bin/env bash
# The benchmark's commands as a user chains them on a small synthetic AOI of
# 4 images: synth -> rectify (a close pair and a pair months apart) -> align
# -> truth (--check-exact) -> masks -> export (--kitti) -> eval (our SGM, MGM and a
# submission, both time bins), each exiting 0 with its files;
# and the error paths: a missing LiDAR, an odd folder list for export, an
# unknown matcher: non-zero exits with a message naming what is wrong.
#   benchmark_cli_test.sh TESSERA_BINARY
source "$(dirname "${BASH_SOURCE[0]}")/../common/cli_test.sh"
cli_test_init benchmark-cli "$1"

"$bin" synth --out aoi --size 256 --images 4 --seed 7 --no-bias --threads 2 > /dev/null
read -r hmin hmax < <(python3 -c 'import json,sys; h=json.load(open(sys.argv[1]))["height_range_m"]; print(h[0], h[1])' aoi/aoi.json)
# Relative image paths, as a user types them: pair.json records them absolute.
"$bin" rectify aoi/images/synth_01.tif aoi/images/synth_02.tif --out rect --height-range "$hmin" "$hmax" --threads 2 > /dev/null
"$bin" rectify aoi/images/synth_01.tif aoi/images/synth_03.tif --out rect13 --height-range "$hmin" "$hmax" --threads 2 > /dev/null
"$bin" align aoi/lidar.tif aoi/truth/dsm.tif --out aligned.tif --threads 2 > /dev/null
"$bin" truth rect aligned.tif --out gt --check-exact 500 --threads 2 > truth.json 2> truth.err
for f in disp_ref.tif disp_sec.tif dy_ref.tif dy_sec.tif lrrl_ref.tif lrrl_sec.tif truth.json; do
  [ -f "gt/$f" ] || fail "tessera truth wrote no gt/$f"
done
python3 - truth.json <<'PY' || fail "tessera truth's summary"
import json, sys
j = json.load(open(sys.argv[1]))
e = j["exact_check"]
assert e["rays"] > 100 and e["max_abs_difference_px"] < 0.01, e
assert j["reference"]["truths"] > 10000, j["reference"]
PY
# Tie points through the CLI: three ground points projected into both images.
read -r lon lat < <(python3 -c 'import json,sys; c=json.load(open(sys.argv[1]))["aoi_lonlat"]; print(sum(p[0] for p in c)/4, sum(p[1] for p in c)/4)' aoi/aoi.json)
ground=$(printf '%s %s %s\n' "$lon" "$lat" "$hmin" "$lon" "$lat" "$hmax" "$lon" "$lat" 0)
paste -d' ' <(printf '%s\n' "$ground" | "$bin" rpc project aoi/images/synth_01.tif) \
            <(printf '%s\n' "$ground" | "$bin" rpc project aoi/images/synth_02.tif) > points.txt
"$bin" truth rect aligned.tif --out gt_points --points points.txt --threads 2 > /dev/null 2>&1
python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["points"] == 3, j' gt_points/tie_points.json ||
  fail "tessera truth --points wrote no tie_points.json with 3 points"
"$bin" masks aligned.tif rect --out gt --threads 2 > /dev/null 2>&1
for f in mask_ref.tif mask_sec.tif mask_ref_image.tif mask_sec_image.tif building_mask.tif masks.json; do
  [ -f "gt/$f" ] || fail "tessera masks wrote no gt/$f"
done
"$bin" truth rect13 aligned.tif --out gt13 --threads 2 > /dev/null 2>&1
"$bin" masks aligned.tif rect13 --out gt13 --threads 2 > /dev/null 2>&1
"$bin" export rect gt rect13 gt13 --out dataset --kitti > /dev/null
for f in README.md pairs.json pairs.csv synth_01_synth_02/meta.json synth_01_synth_02/disp_ref.pfm \
         synth_01_synth_02/mask_ref.png synth_01_synth_02/disp_ref_kitti.png synth_01_synth_02/ref.tif; do
  [ -f "dataset/$f" ] || fail "tessera export wrote no dataset/$f"
done
python3 -c 'import json,sys; m=json.load(open(sys.argv[1])); assert m["reference"]["angles_from"] == "imd", m["reference"]' \
  dataset/synth_01_synth_02/meta.json || fail "meta.json did not find the IMDs of relative image paths"
mkdir sub && cp dataset/synth_01_synth_02/disp_ref.pfm sub/synth_01_synth_02.pfm
"$bin" eval dataset --out scores --matchers sgm,mgm --submission sub --threads 2 > eval.json
python3 - scores/eval.json <<'PY' || fail "tessera eval's report"
import json, sys
j = json.load(open(sys.argv[1]))
rows = {(r["pair"], r["matcher"]): r for r in j["per_pair"]}
sub = rows[("synth_01_synth_02", "sub")]["all"]
assert sub["bad1"] == 0 and sub["density"] == 1, sub
assert rows[("synth_01_synth_03", "sub")]["all"]["density"] == 0  # missing from the submission: all holes
for pair in ("synth_01_synth_02", "synth_01_synth_03"):
    for matcher in ("sgm", "mgm"):
        assert 0 < rows[(pair, matcher)]["all"]["bad1"] < 1, rows[(pair, matcher)]
    assert rows[(pair, "sgm")]["all"] != rows[(pair, "mgm")]["all"], pair
assert j["pairs"] == 2 and j["submission_pairs_missing"] == 1, j["submission_pairs_missing"]
bins = j["by_time_difference"]["sgm"]
assert "<25" in bins and "100-250" in bins, bins.keys()
PY
[ "$(wc -l < dataset/pairs.csv)" -eq 3 ] || fail "pairs.csv: $(cat dataset/pairs.csv)"
[ -f scores/figure10.svg ] || fail "tessera eval wrote no figure10.svg"

# Error paths.
if "$bin" truth rect missing.tif --out x 2> err.txt; then fail "truth with a missing LiDAR exited 0"; fi
grep -q "missing.tif" err.txt || fail "truth's error does not name the file: $(cat err.txt)"
if "$bin" export rect --out x 2> err.txt; then fail "export with one folder exited 0"; fi
grep -q "folders come in pairs" err.txt || fail "export's error: $(cat err.txt)"
if "$bin" eval dataset --out x --matchers nonsense 2> err.txt; then fail "eval with an unknown matcher exited 0"; fi
grep -qi "nonsense" err.txt || fail "eval's error does not name the matcher: $(cat err.txt)"
echo "benchmark commands: ok"
