#!/usr/bin/env bash
# No command destroys its input or a non-file, or reports success when its
# output was lost (issue 19's cases): an output that is an input (same file,
# also through a link), two outputs that are one file, an output that is a
# symbolic link, a FIFO or a device, stdout on a full device, an empty
# --out, --threads beyond the bound, --tile below it, heights far outside
# the RPCs' domain, non-finite or impossible ground points, an unknown
# command asked for its help; an output folder's manifest; multi-band
# images. Each must exit
# non-zero with a message naming the file or option, and leave the input
# byte for byte as it was.
#   cli_safety_test.sh TESSERA_BINARY
source "$(dirname "${BASH_SOURCE[0]}")/common/cli_test.sh"
cli_test_init cli-safety "$1"

"$bin" synth --out aoi --size 96 --images 2 --seed 3 --no-points --threads 2 > /dev/null
a=aoi/images/synth_01.tif b=aoi/images/synth_02.tif
read -r hmin hmax < <(python3 -c 'import json,sys; h=json.load(open(sys.argv[1]))["height_range_m"]; print(h[0], h[1])' aoi/aoi.json)
cp "$a" a_copy.tif
refused() {  # EXPECTED_MESSAGE COMMAND...: must fail, naming it
  local want="$1"
  shift
  if "$bin" "$@" > out.txt 2> err.txt; then fail "accepted: $*"; fi
  grep -q -- "$want" err.txt || fail "'$*': message lacks '$want': $(cat err.txt)"
  cmp -s "$a" a_copy.tif || fail "'$*' changed its input $a"
}
refused "is the input" quicklook "$a" "$a"
ln -s "$PWD/$a" alias.tif
refused "is a symbolic link" quicklook "$a" alias.tif
refused "is the input" match "$a" "$b" "$a" --dmin -8 --dmax 8
refused "same output file" match "$a" "$b" d.tif --dmin -8 --dmax 8 --quicklook d.tif
"$bin" rectify "$a" "$b" --out rect --height-range "$hmin" "$hmax" --threads 2 > /dev/null
refused "is the input" remap "$a" rect/ref_map.tif rect/ref_map.tif
mkdir -p inside && cp "$a" inside/ref_rect.tif && cp inside/ref_rect.tif a_copy.tif && a=inside/ref_rect.tif
refused "is the input" rectify "$a" "$b" --out inside --height-range "$hmin" "$hmax"
a=aoi/images/synth_01.tif && cp "$a" a_copy.tif
mkfifo pipe.png
refused "not a regular file" quicklook "$a" pipe.png
[ -p pipe.png ] || fail "the FIFO was replaced"
refused "must not be empty" rectify "$a" "$b" --out "" --height-range "$hmin" "$hmax"
refused "must be 0 (all cores)" remap "$a" rect/ref_map.tif o.tif --threads 65537
refused "tile side 1" synth --out t --size 96 --images 2 --tile 1
if printf '%s\n' "-81.66 30.32 10" | "$bin" rpc project "$a" > /dev/full 2> err.txt; then
  fail "rpc project > /dev/full exited 0"
fi
grep -q "stdout" err.txt || fail "rpc project > /dev/full: $(cat err.txt)"
refused "leave the RPC's domain" rectify "$a" "$b" --out far --height-range -1e6 1e6
# An output folder's manifest (tessera.json) lists what the command wrote;
# a rerun into the folder removes it first (a failed or killed rerun leaves
# none), and files the rerun did not write are listed apart.
python3 - rect/tessera.json "$PWD/$a" <<'PY' || fail "rect/tessera.json"
import json, sys
m = json.load(open(sys.argv[1]))
names = {f["path"] for f in m["files"]}
assert {"ref_map.tif", "pair.json"} <= names and m["older_files"] == [], m
assert m["command"][1] == "rectify" and m["inputs"][0]["bytes"] > 0, m
assert all(f["digest"] for f in m["files"]), m
PY
echo junk > rect/left_by_someone.txt
refused "leave the RPC's domain" rectify "$a" "$b" --out rect --height-range -1e6 1e6
[ ! -e rect/tessera.json ] || fail "a failed rerun into rect/ left its old manifest"
"$bin" rectify "$a" "$b" --out rect --height-range "$hmin" "$hmax" --threads 2 > /dev/null
python3 -c 'import json,sys; m=json.load(open(sys.argv[1])); assert m["older_files"] == ["left_by_someone.txt"], m' rect/tessera.json ||
  fail "the rerun's manifest: $(cat rect/tessera.json)"
printf '%s\n' "nan 30.32 10" > nan.txt
if "$bin" rpc project "$a" < nan.txt > /dev/null 2> err.txt; then fail "rpc project accepted NaN"; fi
grep -q "must be finite" err.txt || fail "rpc project NaN: $(cat err.txt)"
printf '%s\n' "-81.66 95 10" > lat.txt
if "$bin" rpc project "$a" < lat.txt > /dev/null 2> err.txt; then fail "rpc project accepted latitude 95"; fi
grep -q "latitude must lie in" err.txt || fail "rpc project lat 95: $(cat err.txt)"
if "$bin" nosuch --help > /dev/null 2> err.txt; then fail "tessera nosuch --help exited 0"; fi
grep -q "no command 'nosuch'" err.txt || fail "unknown command: $(cat err.txt)"
# Multi-band images: match uses band 1 and says so; rectify refuses them.
gdal_translate -q -b 1 -b 1 -b 1 "$b" rgb.tif
"$bin" match rgb.tif "$a" d_rgb.tif --dmin -8 --dmax 8 > /dev/null 2> err.txt || fail "match of an RGB image: $(cat err.txt)"
grep -q "rgb.tif has 3 bands; band 1 is matched" err.txt || fail "match did not say which band: $(cat err.txt)"
refused "has 3 bands" rectify "$a" rgb.tif --out rgb_rect --height-range "$hmin" "$hmax"
echo "cli safety: ok"
