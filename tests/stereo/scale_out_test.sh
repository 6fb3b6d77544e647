#!/usr/bin/env bash
# tessera run spread over processes, on a small synthetic AOI (4 images, 6
# pairs), against one uninterrupted one-process run (compare_runs.py: byte
# for byte, timings aside; every run in the same folder, since some files
# record absolute paths):
#  * mpirun -np 2 and -np 3 (--oversubscribe on this 2-core machine): the
#    same files; rank 0 prints the summary, with every rank's stages counted;
#  * job arrays: tessera plan, the pair jobs (two at a time, as an array
#    would), --to align, the truth jobs, --to export, the score jobs, a plain
#    run for the rest: the same files; a job run before its prerequisites is
#    an error that says what to run; --job past the list and a damaged job
#    list are errors;
#  * a rank that fails (a pair whose folder cannot be made) stops the job
#    with an error naming the rank and the pair, and a rerun resumes to the
#    same files;
#  * a tessera without its MPI library refuses to run under mpirun.
# Skipped (exit 77) when this tessera was built without MPI
# (libtessera-mpi.so missing), mpirun is absent, or mpirun cannot start two
# processes of `true` here (the machine's MPI, not tessera).
#   scale_out_test.sh TESSERA_BINARY
source "$(dirname "${BASH_SOURCE[0]}")/../common/cli_test.sh"
cli_test_init scale-out "$1"
plugin_dir="$(dirname "$(realpath "$bin")")/../lib/tessera"
if [ ! -f "$plugin_dir/libtessera-mpi.so" ] || ! command -v mpirun > /dev/null; then
  echo "SKIP: no MPI (libtessera-mpi.so or mpirun missing)"
  exit 77
fi
# Root in CI containers; more ranks than cores.
mpi=(mpirun --allow-run-as-root --oversubscribe)
if ! "${mpi[@]}" -np 2 true > mpi_probe.txt 2>&1; then
  echo "SKIP: mpirun cannot start two processes on this machine: $(head -3 mpi_probe.txt)"
  exit 77
fi

"$bin" synth --out aoi --size 256 --images 4 --seed 7 --threads 2 > /dev/null
"$bin" run aoi/aoi.json --out run --threads 2 --quiet > /dev/null
mv run reference

for np in 2 3; do
  "${mpi[@]}" -np "$np" "$bin" run aoi/aoi.json --out run --threads 1 > "mpi$np.json" 2> "mpi$np.err" ||
    fail "mpirun -np $np: $(tail -5 "mpi$np.err")"
  python3 - "mpi$np.json" "$np" <<'PY' || fail "mpirun -np $np printed $(cat "mpi$np.json")"
import json, sys
lines = [l for l in open(sys.argv[1]) if l.strip()]
assert len(lines) == 1, lines  # rank 0 only
j = json.loads(lines[0])
assert j["ranks"] == int(sys.argv[2]) and j["ran"] == 41 and j["skipped"] == 0 and j["pairs"] == 6, j
PY
  for r in $(seq 1 $((np - 1))); do
    grep -q "^rank $r: .*: done in" "mpi$np.err" || fail "rank $r printed no progress: $(head -3 "mpi$np.err")"
    [ -f "run/logs/rank-$r.jsonl" ] || fail "rank $r wrote no log"
  done
  # The work was shared: more than one rank ran pair stages.
  ranks_with_pairs=$(grep -l '"stage":"rectify"' run/log.jsonl run/logs/rank-*.jsonl | wc -l)
  [ "$ranks_with_pairs" -ge 2 ] || fail "mpirun -np $np: only $ranks_with_pairs rank(s) rectified pairs"
  python3 "$test_common/compare_runs.py" reference run || fail "mpirun -np $np wrote other files than one process"
  rm -rf run
done

# Job arrays.
if "$bin" run aoi/aoi.json --out run --job 0 2> err.txt; then fail "--job before tessera plan was accepted"; fi
grep -q "tessera plan" err.txt || fail "--job before plan: $(cat err.txt)"
"$bin" plan aoi/aoi.json --out run --threads 2 --quiet > plan.txt || fail "tessera plan"
jobs=$(wc -l < run/jobs.jsonl)
[ "$jobs" -eq 18 ] || fail "tessera plan listed $jobs jobs, not 18 (6 pairs x 3)"
grep -q -- "--to align" plan.txt || fail "tessera plan did not say what to run: $(cat plan.txt)"
python3 - run/jobs.jsonl <<'PY' || fail "the job list"
import json, sys
jobs = [json.loads(l) for l in open(sys.argv[1])]
assert [j["job"] for j in jobs] == list(range(18))
first, second, third = jobs[:6], jobs[6:12], jobs[12:]
assert all(j["stages"] == ["rectify", "match", "dsm"] and j["after"] == "pairs" for j in first), first
assert all(j["stages"] == ["truth"] and j["after"] == "align" for j in second), second
assert all(j["stages"] == ["score"] and j["after"] == "export" for j in third), third
assert [j["pair"] for j in first] == [j["pair"] for j in second] == [j["pair"] for j in third] and len({j["pair"] for j in first}) == 6
assert all(a["cost"] >= b["cost"] > 0 for a, b in zip(first, first[1:])), first  # largest first
PY
if "$bin" run aoi/aoi.json --out run --job 6 2> err.txt; then fail "a truth job before align was accepted"; fi
grep -q -- "--to align" err.txt || fail "a truth job before align: $(cat err.txt)"
if "$bin" run aoi/aoi.json --out run --job 18 2> err.txt; then fail "--job 18 of 18 was accepted"; fi
grep -q "lists 18 jobs" err.txt || fail "--job 18: $(cat err.txt)"
seq 0 5 | xargs -P 2 -I K "$bin" run aoi/aoi.json --out run --job K --threads 1 --quiet > /dev/null ||
  fail "the pair jobs"
"$bin" run aoi/aoi.json --out run --to align --threads 2 --quiet > align.json
python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["ran"] == 2, j' align.json ||
  fail "--to align after the pair jobs ran other than fuse and align: $(cat align.json)"
seq 6 11 | xargs -P 2 -I K "$bin" run aoi/aoi.json --out run --job K --threads 1 --quiet > /dev/null ||
  fail "the truth jobs"
if "$bin" run aoi/aoi.json --out run --job 12 2> err.txt; then fail "a score job before the export was accepted"; fi
grep -q -- "--to export" err.txt || fail "a score job before the export: $(cat err.txt)"
"$bin" run aoi/aoi.json --out run --to export --threads 2 --quiet > export.json
python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["ran"] == 1, j' export.json ||
  fail "--to export after the truth jobs ran other than the export: $(cat export.json)"
seq 12 17 | xargs -P 2 -I K "$bin" run aoi/aoi.json --out run --job K --threads 1 --quiet > /dev/null ||
  fail "the score jobs"
"$bin" run aoi/aoi.json --out run --threads 2 --quiet > rest.json
python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["ran"] == 2 and j["skipped"] == 39, j' rest.json ||
  fail "the run after the jobs ran other than eval and report: $(cat rest.json)"
python3 "$test_common/compare_runs.py" reference run || fail "the job array wrote other files than one process"
# A damaged job list is an error naming it.
head -c 40 run/jobs.jsonl > jobs.partial && mv jobs.partial run/jobs.jsonl
if "$bin" run aoi/aoi.json --out run --job 0 2> err.txt; then fail "a damaged job list was accepted"; fi
grep -q "jobs.jsonl: line 1: not a job" err.txt || fail "a damaged job list: $(cat err.txt)"
rm -rf run

# A rank that fails: one pair's folder is a file.
"$bin" run aoi/aoi.json --out run --to pairs --threads 2 --quiet > /dev/null
pair=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["pairs"][2]["id"])' run/pairs.json)
mkdir -p run/pairs
echo "not a folder" > "run/pairs/$pair"
if "${mpi[@]}" -np 2 "$bin" run aoi/aoi.json --out run --threads 1 --quiet > /dev/null 2> fail.err; then
  fail "an MPI run with a broken pair folder succeeded"
fi
grep -Eq "tessera: error: rank [01] of 2: .*$pair" fail.err || fail "the failing rank's error: $(grep -v '^\s*$' fail.err | head -5)"
rm "run/pairs/$pair"
"${mpi[@]}" -np 2 "$bin" run aoi/aoi.json --out run --threads 1 --quiet > resumed.json 2> resumed.err ||
  fail "the rerun after the failure: $(tail -5 resumed.err)"
python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["skipped"] > 0, j' resumed.json ||
  fail "the rerun redid everything: $(cat resumed.json)"
python3 "$test_common/compare_runs.py" reference run || fail "the resumed MPI run wrote other files than one process"

# A tessera built without MPI refuses to run under mpirun (N copies of one
# run would collide in one folder), saying why.
mkdir -p no_mpi/bin no_mpi/lib/tessera
cp "$bin" no_mpi/bin/
cp "$plugin_dir/libtessera-gdal.so" no_mpi/lib/tessera/
if "${mpi[@]}" -np 2 no_mpi/bin/tessera run aoi/aoi.json --out run_no_mpi --quiet > /dev/null 2> no_mpi.err; then
  fail "a tessera without its MPI library ran under mpirun"
fi
grep -q "built without MPI" no_mpi.err || fail "without the MPI library: $(head -3 no_mpi.err)"
[ ! -e run_no_mpi/manifests ] || fail "a tessera without its MPI library started the run"
echo "PASS"
