#!/usr/bin/env python3
"""Compare two `tessera run` output folders file by file.

    compare_runs.py REFERENCE OTHER

Exit 0 when both hold the same files and every file is byte-identical,
except what is a timing by nature: the logs (log.jsonl, and logs/ of MPI
ranks and jobs), the manifests, the report page (its time and memory table),
and in JSON files the keys that are timings, memory or stream statistics
(compared with those keys left out); and the job list of `tessera plan`
(jobs.jsonl), which only a run driven by jobs has.
Prints "N files identical"; otherwise names what differs and exits 1.
Both runs must have run in the same folder (some files record absolute
paths): move the first aside before the second starts.
"""
import json
import os
import re
import sys

TIMING = re.compile(r"seconds|per_s$|per_second|rss|^time$|^stream$|_pass$")


def files(root):
    out = set()
    for folder, _, names in os.walk(root):
        for name in names:
            rel = os.path.relpath(os.path.join(folder, name), root)
            if rel.startswith(("manifests/", "logs/")) or rel in ("log.jsonl", "jobs.jsonl", "report/index.html"):
                continue
            out.add(rel)
    return out


def strip(value):
    if isinstance(value, dict):
        return {k: strip(v) for k, v in value.items() if not TIMING.search(k)}
    if isinstance(value, list):
        return [strip(v) for v in value]
    return value


def main(reference, other):
    fa, fb = files(reference), files(other)
    problems = []
    if fa != fb:
        problems.append("only in one: " + ", ".join(sorted(fa ^ fb)))
    problems += ["temporary file left: " + f for f in sorted(fa | fb) if re.search(r"\.partial-\d+$", f)]
    for rel in sorted(fa & fb):
        pa, pb = os.path.join(reference, rel), os.path.join(other, rel)
        if rel.endswith(".json"):
            with open(pa) as a, open(pb) as b:
                same = strip(json.load(a)) == strip(json.load(b))
        else:
            with open(pa, "rb") as a, open(pb, "rb") as b:
                same = a.read() == b.read()
        if not same:
            problems.append("differs: " + rel)
    if problems:
        print("\n".join(problems))
        return 1
    print(len(fa), "files identical")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
