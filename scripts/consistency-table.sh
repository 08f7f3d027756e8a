#!/usr/bin/env bash
# Consistency over seeds (issue 35): for each scenario and back-end, generates the scenario
# without images at seeds FIRST..LAST, runs it with the labels front-end and the defaults (JCBB,
# decentral, geometric merge) and evaluates it, then prints one Markdown row per scenario and
# back-end: pose ANEES in the team frame (mean over every robot-run, its range, and the 95 %
# bounds of one robot-run), landmark ANEES (mean, range), mean robot ATE and joint ATE, DA F1,
# and the merges' pairs, wrong pairs and recall summed over the seeds.
# Usage: scripts/consistency-table.sh OUT_DIR [FIRST LAST] [SCENARIOS...]
#   BACKENDS="eseif seif ekf" (default) picks the back-ends; BIN the binary.
set -euo pipefail
cd "$(dirname "$0")/.."
out=$1
first=${2:-1} last=${3:-10}
shift $(($# < 3 ? $# : 3))
scenarios=("$@")
[[ ${#scenarios[@]} -gt 0 ]] || scenarios=(tiny two-auvs demo four-auvs-reuse)
bin=${BIN:-./target/release/nekton}
backends=${BACKENDS:-eseif seif ekf}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp/nekton-xdg-$(id -u)}
mkdir -p "$XDG_RUNTIME_DIR" "$out"
commit=$(git rev-parse --short HEAD)
[[ -n $(git status --porcelain --untracked-files=no | head -1) ]] && commit="$commit+dirty"
echo "Measured at commit $commit with scripts/consistency-table.sh (seeds $first–$last, labels front-end, $(nproc) cores)."
echo
echo "| scenario | back-end | pose ANEES mean (range) [95 % bounds of one run] | landmark ANEES mean (range) | robot ATE mean [m] | joint ATE mean [m] | DA F1 mean | merge pairs / wrong / recall |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- |"
for sc in "${scenarios[@]}"; do
  for seed in $(seq "$first" "$last"); do
    ds="$out/$sc-s$seed"
    [[ -d $ds ]] || "$bin" generate "datasets/$sc.toml" --out "$ds" --no-images --seed "$seed" > /dev/null
    for b in $backends; do
      o="$ds-$b"
      [[ -f $o-rep/metrics.json ]] && continue
      rm -rf "$o" "$o-rep"
      "$bin" run "$ds" --out "$o" --frontend labels --backend "$b" > "$o.txt"
      "$bin" eval "$ds" "$o" --out "$o-rep" > /dev/null
    done
  done
  for b in $backends; do
    python3 - "$out" "$sc" "$b" "$first" "$last" <<'PY'
import json, sys
out, sc, b, first, last = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
pose, lm, ate, joint, f1, bounds = [], [], [], [], [], None
pairs = wrong = 0
recall = []
for seed in range(first, last + 1):
    m = json.load(open(f"{out}/{sc}-s{seed}-{b}-rep/metrics.json"))
    r = m["runs"][m["order"][0]]
    for name, rb in sorted(r["robots"].items()):
        pose.append(rb["pose_nees"]["anees"])
        bounds = rb["pose_nees"].get("anees_bounds_95", bounds)
        ate.append(rb["ate_known_start"]["rmse"])
    n = r["map"].get("landmark_nees")
    if n and n.get("anees") is not None:
        lm.append(n["anees"])
    j = r["joint"].get("ate_se3")
    if j:
        joint.append(j["stats"]["rmse"])
    f1.append(r["joint"]["data_association"]["f1"])
    g = r.get("merges")
    if g and g.get("pairs"):
        pairs += g["pairs"]
        wrong += g["pairs"] - g["correct_pairs"]
        if g.get("recall") is not None:
            recall.append(g["recall"])
mean = lambda v: sum(v) / len(v) if v else float("nan")
def rng(v, f="{:.1f}"):
    return f"{f.format(mean(v))} ({f.format(min(v))} – {f.format(max(v))})" if v else "—"
bnd = f" [{bounds[0]:.2f}, {bounds[1]:.2f}]" if bounds else ""
rec = f"{mean(recall):.3f}" if recall else "—"
mer = f"{pairs} / {wrong} / {rec}" if pairs else "—"
jt = f"{mean(joint):.4f}" if joint else "—"
print(f"| `{sc}` | {b} | {rng(pose)}{bnd} | {rng(lm)} | {mean(ate):.4f} | {jt} | {mean(f1):.4f} | {mer} |")
PY
  done
done
