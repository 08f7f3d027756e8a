#!/usr/bin/env bash
# Regenerates the measured numbers of README.md's "Two commands" and "Real path" sections:
#   1. `make demo`'s printed output (the README's sample output), on a fresh out/ directory;
#   2. four-auvs-reuse with images, run with the AprilTag front-end and with the labels
#      front-end (both with the defaults: JCBB, SEIF, decentral, geometric merge), evaluated in
#      one report; a Markdown table of both side by side;
#   3. the demo's data association scored against version-1-style labels (tags whole in the
#      image only), i.e. what the evaluation reported before labels listed tags cut by the edge.
# Everything is stamped with the commit it ran at. Prints Markdown on stdout; takes ~10 minutes
# on 2 cores after the release build. Usage: scripts/readme-numbers.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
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
echo '```'
cat "$out/demo.txt"
echo '```'
printf '\n`nekton demo` wall time: %d s.\n\n' "$(( (end - start) / 1000000000 ))"

# The demo's results against labels without the edge tags (what version-1 labels held).
python3 - "$out/demo/dataset" "$out/demo-v1" <<'PY'
import json, os, shutil, sys
src, dst = sys.argv[1], sys.argv[2]
shutil.copytree(src, dst, ignore=shutil.ignore_patterns("*.png"))
for robot in json.load(open(os.path.join(dst, "manifest.json")))["robots"]:
    path = os.path.join(dst, robot, "labels", "visible.csv")
    lines = open(path).read().splitlines()
    keep = [lines[0]] + [l for l in lines[1:] if float(l.split(",")[-1]) >= 1.0]
    open(path, "w").write("\n".join(keep) + "\n")
PY
$bin eval "$out/demo-v1" "$out/demo/results" --out "$out/demo-v1-report" > /dev/null
python3 - "$out/demo/report/metrics.json" "$out/demo-v1-report/metrics.json" <<'PY'
import json, sys
def da(path):
    m = json.load(open(path))
    run = m["runs"][m["order"][0]]
    return run["joint"]["data_association"]
now, before = da(sys.argv[1]), da(sys.argv[2])
print("| demo data association | labels with edge tags (format 2) | whole tags only (format 1 rule) |")
print("| --- | ---: | ---: |")
for key in ["detections", "true_detections", "false_detections", "precision", "recall", "f1"]:
    f = lambda v: f"{v:.4f}" if isinstance(v, float) else str(v)
    print(f"| {key} | {f(now[key])} | {f(before[key])} |")
print()
PY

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
python3 - "$out" <<'PY'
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
