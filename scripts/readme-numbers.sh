#!/usr/bin/env bash
# Regenerates the measured numbers README.md quotes from the demo and the real path:
#   1. `make demo`'s printed summary (README's sample output), on a fresh out directory, also
#      written to tests/data/demo-summary.txt (tests/demo.rs holds the demo and README to it);
#   2. four-auvs-reuse with images, run with the AprilTag front-end and with the labels
#      front-end (both with the defaults: JCBB, ESEIF, decentral, geometric merge), evaluated in
#      one report; a Markdown table of both side by side.
# Everything is stamped with the commit it ran at. Prints Markdown on stdout; takes ~3 minutes
# on 2 cores after the release build.
# With --check it writes nothing in the repository: it fails (exit 1, naming each line) unless
# the demo prints tests/data/demo-summary.txt exactly, README quotes that file, and every row
# of the four-auvs-reuse table but its wall time is in README as printed.
# Usage: scripts/readme-numbers.sh [--check] [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
check=false
if [[ ${1:-} == --check ]]; then
  check=true
  shift
fi
out=${1:-out/readme}
commit=$(git rev-parse --short HEAD)
dirty=$(git status --porcelain --untracked-files=no | head -1)
[[ -n $dirty ]] && commit="$commit+dirty"
bin=./target/release/nekton
make --quiet build >&2
rm -rf "$out"
mkdir -p "$out"

echo "Measured at commit $commit with scripts/readme-numbers.sh ($(nproc) cores, release build)."
echo
echo '### make demo'
echo
start=$(date +%s%N)
$bin demo --out "$out/demo" > "$out/demo.txt" 2> "$out/demo.err"
end=$(date +%s%N)
# The summary as README quotes it: the out directory written as out/demo, without the
# recording's line (it depends on the build's features).
grep -v '^rerun recording:' "$out/demo.txt" | sed "s|$out/demo|out/demo|g" > "$out/demo-summary.txt"
echo '```'
cat "$out/demo.txt"
echo '```'
printf '\n`nekton demo` wall time: %d s.\n\n' "$(( (end - start) / 1000000000 ))"

echo '### four-auvs-reuse, AprilTag vs labels front-end'
echo
ds="$out/four-auvs-reuse"
$bin generate datasets/four-auvs-reuse.toml --out "$ds" > /dev/null
for fe in apriltag labels; do
  s=$(date +%s%N)
  $bin run "$ds" --out "$out/4a-$fe" --frontend "$fe" > "$out/4a-$fe.txt"
  e=$(date +%s%N)
  echo "$(( (e - s) / 1000000 ))" > "$out/4a-$fe.wall"
done
$bin eval "$ds" "$out/4a-apriltag" "$out/4a-labels" --out "$out/4a-report" > /dev/null
python3 - "$out" <<'PY' | tee "$out/4a-table.md"
import json, sys
out = sys.argv[1]
m = json.load(open(f"{out}/4a-report/metrics.json"))
cols = m["order"]
def g(run, *path):
    v = m["runs"][run]
    for p in path:
        if v is None:
            return None
        v = v.get(p) if isinstance(v, dict) else None
    return v
def f(v, d=3):
    if v is None:
        return "–"
    return f"{v:.{d}f}" if isinstance(v, float) else str(v)
rows = [
    ("run wall time [s]", lambda r: int(open(f"{out}/4a-{r.split('-')[-1]}.wall").read()) / 1000.0),
    ("merge records", lambda r: g(r, "merges", "merges")),
    ("matched pairs (correct)", lambda r: f"{g(r, 'merges', 'pairs')} ({g(r, 'merges', 'correct_pairs')})"),
    ("merge precision", lambda r: g(r, "merges", "precision")),
    ("merge recall / of received", lambda r: f"{f(g(r, 'merges', 'recall'))} / {f(g(r, 'merges', 'recall_received'))}"),
    ("joint ATE, one SE(3) fit [m]", lambda r: g(r, "joint", "ate_se3", "stats", "rmse")),
    ("map landmarks / tags observed", lambda r: f"{g(r, 'map', 'landmarks')} / {g(r, 'map', 'observed_tags')}"),
    ("landmarks standing for no tag", lambda r: g(r, "map", "landmarks") - g(r, "map", "matched")),
    ("tags duplicated in the map", lambda r: g(r, "map", "duplicated_tags")),
    ("map RMSE (SE(3) fit) [m]", lambda r: g(r, "map", "rmse_se3_m")),
    ("map OSPA [m]", lambda r: g(r, "map", "ospa", "distance_m")),
    ("detections (false)", lambda r: f"{g(r, 'joint', 'data_association', 'detections')} ({g(r, 'joint', 'data_association', 'false_detections')})"),
    ("DA precision / recall", lambda r: f"{f(g(r, 'joint', 'data_association', 'precision'))} / {f(g(r, 'joint', 'data_association', 'recall'))}"),
]
print("| four-auvs-reuse (100 s, defaults) | " + " | ".join(f"`--frontend {c.split('-')[-1]}`" for c in cols) + " |")
print("| --- | " + " | ".join("---:" for _ in cols) + " |")
for name, fn in rows:
    print(f"| {name} | " + " | ".join(f(fn(c)) for c in cols) + " |")
PY

if ! $check; then
  cp "$out/demo-summary.txt" tests/data/demo-summary.txt
  exit 0
fi
status=0
if ! diff -u tests/data/demo-summary.txt "$out/demo-summary.txt" >&2; then
  echo "check: the demo's summary is not tests/data/demo-summary.txt" >&2
  status=1
fi
python3 - "$out" <<'PY' || status=1
import sys
out = sys.argv[1]
readme = open("README.md").read()
summary = open("tests/data/demo-summary.txt").read()
bad = 0
if "```\n" + summary not in readme:
    print("check: README's demo block is not tests/data/demo-summary.txt", file=sys.stderr)
    bad = 1
table = [l for l in open(f"{out}/4a-table.md").read().splitlines() if l.startswith("| ")]
for line in table:
    if line.startswith("| run wall time") or line.startswith("| ---"):
        continue
    if line not in readme.splitlines():
        print(f"check: README lacks the four-auvs-reuse row: {line}", file=sys.stderr)
        bad = 1
sys.exit(bad)
PY
if [[ $status == 0 ]]; then
  echo "check: README's demo summary and four-auvs-reuse table are what this commit prints" >&2
fi
exit $status
