#!/usr/bin/env bash
# The bad-input table (issue 19): every reader the commands use gets empty,
# truncated, wrong-type and corrupt files, and every command gets nonsense
# options. Each row must end in a clear error: exit status 1 (an input
# error: not 0, not 2 "internal error", not a signal) or CLI11's usage
# status (103-114) for options, a message of at most 3 lines, without raw
# bytes of the input, that names the bad file (its base name) or the option, every input byte for byte as it was, and no output
# under its final name. A new reader or command adds rows, not code.
#   bad_input_test.sh TESSERA_BINARY
# BAD_INPUT_TABLE=FILE: the cases tried, as TSV (case, exit status,
# command, first line of the message), for reports.
#
# Readers: GeoTIFF (pixels and RPC tags), PNG, chip, the RPC sidecars
# (.RPB, _RPC.TXT) and DigitalGlobe XML, the .IMD, KML and GeoJSON, the run
# configuration (JSON), LAS. The tile store has no command that reads one
# (it is the engine's scratch): its reader is covered by its unit tests and
# its fuzz target.
source "$(dirname "${BASH_SOURCE[0]}")/common/cli_test.sh"
cli_test_init bad-input "$1"

# --- good inputs ---------------------------------------------------------
"$bin" synth --out aoi --size 96 --images 2 --seed 5 --threads 2 > /dev/null
img=aoi/images/synth_01.tif
sec=aoi/images/synth_02.tif
read -r hmin hmax < <(python3 -c 'import json,sys; h=json.load(open(sys.argv[1]))["height_range_m"]; print(h[0], h[1])' aoi/aoi.json)
"$bin" quicklook "$img" good.png > /dev/null
"$bin" convert "$img" good.chip > /dev/null
# The RPC's text forms beside copies of the image without RPC tags (GDAL's
# baseline TIFF profile writes them as sidecars), its XML form, a LAS file.
gdal_translate -q -co PROFILE=BASELINE -co RPB=YES "$img" plain_rpb.tif
gdal_translate -q -co PROFILE=BASELINE -co RPB=NO -co RPCTXT=YES "$img" plain_txt.tif
rm -f plain_rpb.IMD plain_txt.IMD
python3 - plain_txt_RPC.TXT good.XML good.las <<'PY'
import struct, sys
rpc = {}
for line in open(sys.argv[1]):
    key, value = line.split(":", 1)
    rpc[key.strip()] = value.strip()
tags = {"LINE_OFF": "LINEOFFSET", "SAMP_OFF": "SAMPOFFSET", "LAT_OFF": "LATOFFSET", "LONG_OFF": "LONGOFFSET",
        "HEIGHT_OFF": "HEIGHTOFFSET", "LINE_SCALE": "LINESCALE", "SAMP_SCALE": "SAMPSCALE",
        "LAT_SCALE": "LATSCALE", "LONG_SCALE": "LONGSCALE", "HEIGHT_SCALE": "HEIGHTSCALE"}
with open(sys.argv[2], "w") as f:
    f.write("<isd><RPB><SATID>SYNTH</SATID><IMAGE>\n")
    for k, t in tags.items():
        f.write(f"<{t}>{rpc[k]}</{t}>\n")
    for k, t in [("LINE_NUM_COEFF", "LINENUMCOEF"), ("LINE_DEN_COEFF", "LINEDENCOEF"),
                 ("SAMP_NUM_COEFF", "SAMPNUMCOEF"), ("SAMP_DEN_COEFF", "SAMPDENCOEF")]:
        f.write(f"<{t}List><{t}>" + " ".join(rpc[f"{k}_{i}"] for i in range(1, 21)) + f"</{t}></{t}List>\n")
    f.write("</IMAGE></RPB></isd>\n")
# LAS 1.2, point format 0, 400 points on a 20 x 20 m grid in UTM 17N
# (a GeoTIFF-keys record: ProjectedCSTypeGeoKey = 32617).
geokeys = struct.pack("<8H", 1, 1, 0, 1, 3072, 0, 1, 32617)
vlr = struct.pack("<H16sHH32s", 0, b"LASF_Projection", 34735, len(geokeys), b"") + geokeys
points = [(434000.0 + i, 3355000.0 + j, 10.0 + 0.1 * i) for i in range(20) for j in range(20)]
scale, offset = 0.01, (434000.0, 3355000.0, 0.0)
header = struct.pack("<4sHH16sBB32s32sHHHIIBHI5I", b"LASF", 0, 0, b"", 1, 2, b"tessera test", b"bad_input_test",
                     1, 2026, 227, 227 + len(vlr), 1, 0, 20, len(points), len(points), 0, 0, 0, 0)
header += struct.pack("<3d3d6d", scale, scale, scale, *offset, 434019.0, 434000.0, 3355019.0, 3355000.0, 11.9, 10.0)
assert len(header) == 227
with open(sys.argv[3], "wb") as f:
    f.write(header + vlr)
    for x, y, z in points:
        f.write(struct.pack("<iiiHBBbBH", round((x - offset[0]) / scale), round((y - offset[1]) / scale),
                            round(z / scale), 0, 1 | (1 << 3), 2, 0, 0, 0))
PY
gdal_translate -q -b 1 -b 1 -b 1 "$sec" rgb.tif
gdal_translate -q -srcwin 0 0 1 1 "$sec" one.tif
cp aoi/images/synth_01.IMD good.IMD
echo "-81.66 30.32 10" > point.txt
echo '{"type": "FeatureCollection", "features": []}' > empty.geojson
kml=aoi/aoi.kml
las=good.las
# Every good input must work before its bad forms mean anything.
"$bin" rpc project plain_rpb.tif < point.txt > /dev/null || fail "the .RPB sidecar does not load"
"$bin" rpc project plain_txt.tif < point.txt > /dev/null || fail "the _RPC.TXT sidecar does not load"
"$bin" rpc project good.XML < point.txt > /dev/null || fail "the XML does not load"
"$bin" lidar good.las --out good_las.tif --gsd 1 > /dev/null || fail "the LAS file does not load"
"$bin" keypoints "$img" --out good.kp > /dev/null || fail "the keypoint file is not written"
"$bin" keypoints good.kp --info > /dev/null || fail "the keypoint file does not load"

# --- the ways a file goes bad ----------------------------------------------
# spoil KIND GOOD BAD: BAD made from GOOD (BAD keeps its name: the reader sees
# the extension it expects).
spoil() {
  local kind="$1" good="$2" bad="$3" size
  size="$(stat -c %s "$good")"
  case "$kind" in
    empty) : > "$bad" ;;
    truncated) head -c $((size / 2)) "$good" > "$bad" ;;
    # Another kind of file: a binary one for a text reader, a text one for a
    # binary reader (GDAL reads rasters by content, not by their extension).
    wrong-type) if grep -Iq . "$good"; then cp good.png "$bad"; else cp aoi/aoi.json "$bad"; fi ;;
    text) printf 'just text\nno = "value";\n' > "$bad" ;;
    # 64 bytes of 0xff from a third of the way in: the header's offsets and
    # counts for small headers, the compressed stream for large files.
    corrupt) cp "$good" "$bad"; printf '\xff%.0s' $(seq 64) |
               dd of="$bad" bs=1 seek=$((size / 3)) conv=notrunc status=none ;;
    # header or header@OFFSET: 16 bytes of 0xff from OFFSET (default 4, past
    # the magic: a TIFF's first IFD offset, a PNG's IHDR, a chip's fields).
    header*) local at="${kind#header@}"; [ "$at" != "$kind" ] || at=4
             cp "$good" "$bad"; printf '\xff%.0s' $(seq 16) | dd of="$bad" bs=1 seek="$at" conv=notrunc status=none ;;
    *) fail "unknown kind $kind" ;;
  esac
}

# snapshot / unchanged: every input file of the work folder, byte for byte.
# The test's own files live in .state/, outside the snapshot.
mkdir .state
snapshot() { find . -path ./.state -prune -o -type f -print0 | sort -z | xargs -0 sha1sum > .state/inputs.sha1; }
unchanged() { sha1sum --quiet -c .state/inputs.sha1 > /dev/null 2>&1; }

cases=0
# expect_error WANT OUTPUT COMMAND...: fails with status 1 (or CLI11's usage
# statuses), stderr holds WANT, inputs unchanged, no file named OUTPUT* (an
# empty folder is not an output).
expect_error() {
  local want="$1" output="$2"
  shift 2
  cases=$((cases + 1))
  snapshot
  local status=0
  "$bin" "$@" > .state/case.out 2> .state/case.err < /dev/null || status=$?
  [ "$status" -ne 0 ] || fail "accepted: tessera $*"
  if ! { [ "$status" -eq 1 ] || { [ "$status" -ge 103 ] && [ "$status" -le 114 ]; }; }; then
    fail "tessera $*: exit status $status (1 or a usage status expected): $(cat .state/case.err)"
  fi
  grep -qF -- "$want" .state/case.err || fail "tessera $*: the message does not name '$want': $(cat .state/case.err)"
  [ "$(grep -c . .state/case.err)" -le 3 ] || fail "tessera $*: more than 3 lines of error: $(cat .state/case.err)"
  if LC_ALL=C grep -q '[^[:print:][:space:]]' .state/case.err; then
    fail "tessera $*: raw bytes of the input in the message: $(cat -v .state/case.err)"
  fi
  unchanged || fail "tessera $*: changed an input"
  if [ -n "$output" ] && compgen -G "$output*" > /dev/null && [ -n "$(find $output* -type f)" ]; then
    fail "tessera $*: left $(find $output* -type f)"
  fi
  printf '%s\t%s\t%s\t%s\n' "$case_label" "$status" "$*" "$(head -1 .state/case.err)" >> .state/table.tsv
}
: > .state/table.tsv

# --- readers ---------------------------------------------------------------
# Each row: READER KINDS GOOD_FILE BAD_NAME COMMAND (the bad file as {} ).
# The message must name the bad file. Pixel data has no checksum in a
# GeoTIFF (a corrupted zstd tile decodes to other pixels without an error)
# nor in a chip (raw mapped blocks; the chip's header has one): those two get
# a corrupt header instead, as LAS points do (at byte 96: the point data's
# offset, format, record length and count). PNG chunks have CRCs: PNGs get both.
while IFS='|' read -r reader kinds good bad command; do
  [ -n "$reader" ] || continue
  for kind in $kinds; do
    rm -rf bad && mkdir bad
    spoil "$kind" "$good" "bad/$bad"
    # A sidecar goes beside a copy of its image; other files stand alone.
    case "$bad" in
      *.RPB) cp plain_rpb.tif "bad/${bad%.RPB}.tif" ;;
      *_RPC.TXT) cp plain_txt.tif "bad/${bad%_RPC.TXT}.tif" ;;
    esac
    case_label="$reader $kind"
    # shellcheck disable=SC2086
    expect_error "$bad" "out_$reader" ${command//\{\}/bad/$bad}
  done
done <<EOF
geotiff|empty truncated wrong-type header|$img|img.tif|quicklook {} out_geotiff.png
geotiff|empty truncated header|$img|img.tif|convert {} out_geotiff.chip
geotiff|truncated header|$img|img.tif|rectify {} $sec --out out_geotiff --height-range $hmin $hmax
geotiff|empty wrong-type|$img|img.tif|rpc project {}
png|empty truncated wrong-type corrupt header|good.png|l.png|match {} good.png out_png.tif --dmin -4 --dmax 4
chip|empty truncated wrong-type header|good.chip|c.chip|quicklook {} out_chip.png
chip|truncated header|good.chip|c.chip|convert {} out_chip.tif
rpb|empty text truncated corrupt|plain_rpb.RPB|s.RPB|rpc project bad/s.tif
rpctxt|empty text truncated corrupt|plain_txt_RPC.TXT|s_RPC.TXT|rpc project bad/s.tif
xml|empty text truncated corrupt|good.XML|r.XML|rpc project {}
imd|empty text truncated corrupt|good.IMD|i.IMD|toa $img --imd {} --out out_imd.tif
kml|empty text truncated corrupt|$kml|a.kml|chips $img --aoi {} --out out_kml --height-range $hmin $hmax
geojson|empty text truncated|empty.geojson|a.geojson|chips $img --aoi {} --out out_geojson --height-range $hmin $hmax
config|empty text truncated wrong-type|aoi/aoi.json|c.json|run {} --out out_config
las|empty text truncated header@96|$las|p.las|lidar {} --out out_las.tif --gsd 1
kp|empty text truncated wrong-type corrupt header@8|good.kp|k.kp|keypoints {} --info
EOF

# --- nonsense options --------------------------------------------------------
# Each row: WANT|COMMAND: the message must hold WANT (the option, or the
# value it was given); {empty} stands for an empty argument.
while IFS='|' read -r want command; do
  [ -n "$want" ] || continue
  read -r -a words <<< "$command"
  for i in "${!words[@]}"; do [ "${words[$i]}" != "{empty}" ] || words[i]=""; done  # an empty argument
  case_label="option"
  expect_error "$want" "" "${words[@]}"
done <<EOF
--threads|remap $img aoi/images/synth_02.tif o.tif --threads -1
--memory|quicklook $img o.png --memory 0
--memory|convert $img o.chip --memory 12Q
--tile|convert $img o.chip --tile 0
--level|convert $img o.tif --level 99
dmin = 8|match $img $sec o.tif --dmin 8 --dmax -8
--height-range|rectify $img $sec --out o --height-range $hmax $hmin
--height-range|chips $img --aoi $kml --out o --height-range nan 10
--margin|chips $img --aoi $kml --out o --height-range $hmin $hmax --margin -5
partial cover 'maybe'|chips $img --aoi $kml --out o --height-range $hmin $hmax --partial maybe
size = 0|synth --out o --size 0
images = 1|synth --out o --size 96 --images 1
centre_lon_deg = 1000|synth --out o --size 96 --lon 1000
--gsd|lidar $las --out o.tif --gsd 0
--window|keypoints $img --out o.kp --window 10
--margin|keypoints $img --out o.kp --margin -1
--max-keypoints|keypoints $img --out o.kp --max-keypoints 0
--info|keypoints $img
--gsd|lidar $las --out o.tif --gsd -2
no stage 'nosuch'|run aoi/aoi.json --out o --to nosuch
--from|run aoi/aoi.json --out o --from eval --to chips
--memory|run aoi/aoi.json --out o --memory 1
--reference|adjust aoi/images --out o --height-range $hmin $hmax --reference nosuch
gauge 'sideways'|adjust aoi/images --out o --height-range $hmin $hmax --gauge sideways
has 3 bands|rectify $img rgb.tif --out o --height-range $hmin $hmax
is 1 x 1 pixels|rectify $img one.tif --out o --height-range $hmin $hmax
--out|toa $img --out {empty}
must not be empty|quicklook $img {empty}
--block|convert $img o.tif --block 17
--tile|rectify $img $sec --out o --height-range $hmin $hmax --tile 8
--threads|match $img $sec o.tif --dmin -4 --dmax 4 --threads 100000
EOF
echo "bad input: $cases cases, every one a clear error with its inputs unchanged"
[ -z "${BAD_INPUT_TABLE:-}" ] || cp .state/table.tsv "$BAD_INPUT_TABLE"  # case, status, command, first line of the message
