#!/usr/bin/env bash
# tessera run on a small synthetic AOI (4 images, 6 pairs):
#  * the aoi.json tessera synth writes runs as is, end to end, with every
#    stage's files, and a rerun skips every stage;
#  * its HTML report, rendered by headless Chromium, loads every image and
#    has rows in every table;
#  * killed with SIGKILL mid-stage at four points (the bundle adjustment, a
#    rectification, a ground truth, the export) and rerun each time, the run ends with the
#    files of an uninterrupted run, byte for byte (JSON figures that are
#    timings or memory aside; both runs ran in the same folder, since some
#    files record their absolute paths);
#  * tessera adjust alone writes the run's corrected RPCs; tessera chips cuts
#    the AOI's polygon out of its images; tessera toa
#    writes a reflectance image with the image's RPC;
#  * from full scenes, the chips and toa stages cut them to the AOI and make
#    reflectance images the rest of the run goes on from;
#  * --from reruns the stages from there; --to stops; --print-config writes
#    every option; an unknown key, a bad value and a missing LiDAR are errors
#    naming the key or the file.
#   run_cli_test.sh TESSERA_BINARY
source "$(dirname "${BASH_SOURCE[0]}")/../common/cli_test.sh"
cli_test_init run-cli "$1"

"$bin" synth --out aoi --size 256 --images 4 --seed 7 --threads 2 > /dev/null

# The reference: one uninterrupted run, moved aside.
"$bin" run aoi/aoi.json --out run --threads 2 --quiet > first.json
python3 - first.json <<'PY' || fail "the first run's summary line"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["ran"] == 41 and j["skipped"] == 0 and j["pairs"] == 6, j
PY
for f in adjust/rpcs.json adjust/adjust.json adjust/synth_01.RPB pairs.json config.json log.jsonl summary.json report/index.html fused/dsm.tif fused/hillshade.png aligned/lidar.tif \
         pairs/synth_01_synth_02/rect/pair.json pairs/synth_01_synth_02/disparity.tif pairs/synth_01_synth_02/dsm.tif \
         pairs/synth_01_synth_02/truth/disp_ref.tif pairs/synth_01_synth_02/truth/mask_ref.tif \
         dataset/pairs.csv dataset/synth_01_synth_02/meta.json eval/eval.json eval/figure10.svg; do
  [ -f "run/$f" ] || fail "tessera run wrote no $f"
done
python3 - run/summary.json <<'PY' || fail "summary.json"
import json, sys
j = json.load(open(sys.argv[1]))
assert len(j["pairs"]) == 6, len(j["pairs"])
for stage in ("adjust", "pairs", "rectify", "match", "dsm", "fuse", "align", "truth", "export", "eval"):
    s = j["stages"][stage]
    assert s["seconds"] > 0 and s["peak_rss_mib"] > 0, (stage, s)
assert j["stages"]["rectify"]["items"] == 6
adjust = j["stages"]["adjust"]["summary"]  # the AOI's injected biases found: sub-pixel residuals after
assert adjust["residual_median_px"]["before"] > 0.2 and adjust["residual_median_px"]["after"] < 0.15, adjust
align = j["stages"]["align"]["summary"]
assert align["after"]["median_abs_m"] < align["before"]["median_abs_m"], align
for pair, figures in j["per_pair"].items():
    assert figures["rectify"]["rectification_error_px"]["points"] > 1000, (pair, figures["rectify"])
    assert figures["truth"]["reference"]["truths"] > 10000, (pair, figures["truth"])
    assert 0.15 < figures["match"]["density"] <= 1, (pair, figures["match"])  # of the whole rectified frame
rows = [r for r in j["evaluation"]["per_pair"] if r["matcher"] == "sgm"]
assert len(rows) == 6 and all(0 < r["all"]["bad1"] < 1 for r in rows), rows
PY
# The run's scores, evaluated pair by pair and pooled, are what tessera eval
# writes for its dataset in one go.
"$bin" eval run/dataset --out eval_whole --matchers sgm --threads 2 > /dev/null || fail "tessera eval on the run's dataset"
for f in eval.csv figure10.svg; do
  cmp -s run/eval/$f eval_whole/$f || fail "the run's pooled $f differs from tessera eval's"
done
"$bin" run aoi/aoi.json --out run --threads 2 --quiet > again.json
python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["ran"] == 0 and j["skipped"] == 41, j' again.json ||
  fail "a rerun of a complete run redid stages: $(cat again.json)"
# The report as a person sees it: headless Chromium renders it; every image
# loads (the page's own check sets data-images-loaded / -failed on body) and
# every table has rows.
chromium_bin="$(command -v chromium || command -v chromium-browser || true)"
[ -n "$chromium_bin" ] || fail "no chromium to render the report (scripts/dev.sh test installs it)"
"$chromium_bin" --headless --no-sandbox --disable-gpu --virtual-time-budget=10000 \
  --dump-dom "file://$work/run/report/index.html" > dom.html 2> chromium.err || fail "chromium: $(tail -3 chromium.err)"
python3 - dom.html <<'PY' || fail "the rendered report"
import re, sys
from html.parser import HTMLParser
class Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.body, self.tables, self.images, self.depth = {}, [], 0, 0
    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "body": self.body = a
        if tag == "img": self.images += 1
        if tag == "table": self.tables.append(0)
        if tag == "tr" and self.tables: self.tables[-1] += 1
p = Page()
p.feed(open(sys.argv[1]).read())
loaded, failed = int(p.body.get("data-images-loaded", -1)), int(p.body.get("data-images-failed", -1))
assert p.images >= 6 * 4 + 1 and loaded == p.images and failed == 0, (p.images, loaded, failed)
assert len(p.tables) >= 6 and all(rows >= 2 for rows in p.tables), p.tables  # a header and at least one row
PY
mv run reference

# Killed mid-stage three times, resumed each time.
kill_during() {  # STAGE ITEM_PATTERN: start a run, SIGKILL it once that item has started
  "$bin" run aoi/aoi.json --out run --threads 2 --quiet > /dev/null 2>&1 &
  local pid=$! waited=0
  until grep -q "\"event\":\"start\",\"item\":\"$2\",\"stage\":\"$1\"" run/log.jsonl 2>/dev/null; do
    sleep 0.05
    waited=$((waited + 1))
    kill -0 "$pid" 2>/dev/null || fail "the run ended before $1 $2 started"
    [ "$waited" -lt 2400 ] || fail "$1 $2 did not start within 2 minutes"
  done
  sleep 0.15
  kill -9 "$pid" 2>/dev/null || true
  wait "$pid" 2>/dev/null || true
}
kill_during adjust ""
kill_during rectify synth_02_synth_03
kill_during truth synth_01_synth_02
kill_during export ""
"$bin" run aoi/aoi.json --out run --threads 2 --quiet > resumed.json
python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); assert 0 < j["ran"] < 41 and j["skipped"] > 0, j' resumed.json ||
  fail "the resumed run: $(cat resumed.json)"
ls run/manifests | grep -q partial && fail "a temporary file survived in run/manifests"
python3 "$test_common/compare_runs.py" reference run ||
  fail "the resumed run's files differ from an uninterrupted run's"

# --from and --to.
"$bin" run aoi/aoi.json --out run --threads 2 --quiet --from truth --to export > from.json
python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["ran"] == 7 and j["skipped"] == 26, j' from.json ||
  fail "--from truth --to export: $(cat from.json)"

# Full scenes: the chips stage cuts them to a smaller polygon (the AOI's
# central half), the toa stage turns the chips into reflectance, and the run
# goes on from those to the end; a rerun skips every stage.
python3 - aoi/aoi.json aoi/scenes.json <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
j["scenes"] = j.pop("images")
p = j["aoi_lonlat"]
cx, cy = sum(q[0] for q in p) / len(p), sum(q[1] for q in p) / len(p)
j["aoi_lonlat"] = [[cx + 0.5 * (q[0] - cx), cy + 0.5 * (q[1] - cy)] for q in p]
j["toa"] = {"enabled": True}
json.dump(j, open(sys.argv[2], "w"))
PY
"$bin" run aoi/scenes.json --out run_scenes --threads 2 --quiet > scenes.json 2> scenes.err || fail "a run from scenes: $(tail -3 scenes.err)"
python3 - scenes.json run_scenes <<'PY' || fail "the run from scenes"
import json, os, sys
j, run = json.load(open(sys.argv[1])), sys.argv[2]
assert j["ran"] == 41 + 1 + 4 and j["pairs"] == 6, j  # the chips stage, and toa once per image
chips = json.load(open(os.path.join(run, "chips", "chips.json")))["chips"]
assert len(chips) == 4 and all(c["window"]["width"] < 256 and c["window"]["height"] < 256 for c in chips), chips
s = json.load(open(os.path.join(run, "summary.json")))
assert s["stages"]["chips"]["summary"]["chips"] == 4 and s["stages"]["toa"]["items"] == 4, s["stages"]
for image, t in s["stages"]["toa"]["per_image"].items():
    r = t["bands"][0]["reflectance"]
    assert r["valid"] > 0 and 0.05 < r["mean"] < 0.5, (image, r)
adjusted = json.load(open(os.path.join(run, "adjust", "adjust.json")))
assert adjusted["after"]["median_px"] < 0.15, adjusted["after"]  # the chips' RPCs, adjusted
meta = json.load(open(os.path.join(run, "dataset", "synth_01_synth_02", "meta.json")))
assert meta["pixels"].startswith("float32 reflectance"), meta["pixels"]
rows = [r for r in s["evaluation"]["per_pair"] if r["matcher"] == "sgm"]
assert len(rows) == 6 and all(0 < r["all"]["bad1"] < 0.6 for r in rows), rows  # SGM on reflectance as on DN
PY
"$bin" rpc angles run_scenes/toa/synth_02.tif > /dev/null 2>&1 || fail "the toa stage's image has no usable RPC"
"$bin" run aoi/scenes.json --out run_scenes --threads 2 --quiet > scenes_again.json
python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["ran"] == 0 and j["skipped"] == 46, j' scenes_again.json ||
  fail "a rerun of the run from scenes redid stages: $(cat scenes_again.json)"

# The resolved configuration, and errors.
"$bin" run aoi/aoi.json --print-config > resolved.json
python3 - resolved.json <<'PY' || fail "--print-config"
import json, os, sys
j = json.load(open(sys.argv[1]))
assert os.path.isabs(j["lidar"]) and j["match"]["paths"] == 8 and j["rectify"]["tile"] == 500, j
assert len(j["images"]) == 4 and j["pairs"]["intersection_max_deg"] == 45
PY
python3 - aoi/aoi.json aoi/bad_key.json aoi/bad_value.json aoi/no_lidar.json <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
k = dict(j, rectify={"tiel": 300})
json.dump(k, open(sys.argv[2], "w"))
v = dict(j, match={"paths": 6})
json.dump(v, open(sys.argv[3], "w"))
m = dict(j, lidar="missing_lidar.tif")
json.dump(m, open(sys.argv[4], "w"))
PY
if "$bin" run aoi/bad_key.json --out x 2> err.txt; then fail "an unknown key was accepted"; fi
grep -q "unknown key 'rectify.tiel'" err.txt || fail "unknown key message: $(cat err.txt)"
if "$bin" run aoi/bad_value.json --out x 2> err.txt; then fail "match.paths = 6 was accepted"; fi
grep -q "match.paths" err.txt || fail "bad value message: $(cat err.txt)"
if "$bin" run aoi/no_lidar.json --out x2 --quiet --to align 2> err.txt; then fail "a missing LiDAR was accepted"; fi
grep -q "missing_lidar.tif" err.txt || fail "missing LiDAR message: $(cat err.txt)"

# tessera adjust on its own: the same corrected RPCs as the run's adjust
# stage (same defaults), and the errors a user meets first.
read -r hmin hmax < <(python3 -c 'import json,sys; h=json.load(open(sys.argv[1]))["height_range_m"]; print(h[0], h[1])' aoi/aoi.json)
"$bin" adjust aoi/images --out adjusted --height-range "$hmin" "$hmax" --threads 2 > adjust.json 2> adjust.err ||
  fail "tessera adjust: $(cat adjust.err)"
cmp adjusted/rpcs.json reference/adjust/rpcs.json || fail "tessera adjust and the run's adjust stage differ"
[ -f adjusted/synth_04.RPB ] || fail "tessera adjust wrote no synth_04.RPB"
if "$bin" adjust aoi/images --out adjusted2 2> err.txt; then fail "adjust without heights was accepted"; fi
grep -q "give the scene's heights" err.txt || fail "adjust without heights: $(cat err.txt)"
if "$bin" adjust aoi/images/synth_01.tif --out adjusted2 --height-range "$hmin" "$hmax" 2> err.txt; then
  fail "adjust of one image was accepted"
fi
grep -q "at least 2 images" err.txt || fail "adjust of one image: $(cat err.txt)"

# tessera chips: the synthetic AOI's own polygon cut from its images; far
# away, every image is skipped; a file that is not a polygon is an error.
"$bin" chips aoi/images --aoi aoi/aoi.kml --out chips --height-range "$hmin" "$hmax" --threads 2 > chips.txt 2> chips.err ||
  fail "tessera chips: $(cat chips.err)"
grep -q "4 chips of 4 images" chips.txt || fail "tessera chips: $(cat chips.txt)"
for f in synth_01.tif synth_01_RPC.TXT synth_01.IMD chips.json; do [ -f "chips/$f" ] || fail "tessera chips wrote no $f"; done
"$bin" rpc angles chips/synth_03.tif > /dev/null 2>&1 || fail "a chip has no usable RPC"
python3 - aoi/aoi.kml far.kml <<'PY'
import re, sys
text = open(sys.argv[1]).read()
far = re.sub(r"(-?\d+\.\d+),(-?\d+\.\d+)", lambda m: f"{float(m.group(1)) + 1.0},{m.group(2)}", text)
open(sys.argv[2], "w").write(far)
PY
"$bin" chips aoi/images --aoi far.kml --out chips_far --height-range "$hmin" "$hmax" > far.txt 2>&1 || fail "chips far away: $(cat far.txt)"
grep -q "0 chips of 4 images" far.txt && grep -q "skipped, does not cover the AOI" far.txt || fail "chips far away: $(cat far.txt)"
if "$bin" chips aoi/images --aoi aoi/aoi.json --out chips_bad --height-range "$hmin" "$hmax" 2> err.txt; then
  fail "chips took a JSON configuration for a polygon"
fi
grep -q "aoi.json" err.txt || fail "chips with a bad AOI: $(cat err.txt)"

# tessera toa: the synthetic image's reflectance (its .IMD is calibrated so
# that a flat sunlit surface reads about its albedo), float32, with the RPC.
"$bin" toa aoi/images/synth_01.tif --out toa.tif --threads 2 > toa.json 2> toa.err || fail "tessera toa: $(cat toa.err)"
python3 - toa.json <<'PY' || fail "tessera toa's figures: $(cat toa.json)"
import json, sys
b = json.load(open(sys.argv[1]))["bands"]
assert len(b) == 1 and b[0]["band"] == "P", b
r = b[0]["reflectance"]
assert r["valid"] == 256 * 256 and 0.05 < r["mean"] < 0.5 and r["min"] > -0.05, r
PY
"$bin" rpc angles toa.tif > /dev/null 2>&1 || fail "toa.tif lost the image's RPC"
if "$bin" toa aoi/images/synth_01.tif --out aoi/images/synth_01.tif 2> err.txt; then fail "toa overwrote its input"; fi
echo "tessera run: ok"
