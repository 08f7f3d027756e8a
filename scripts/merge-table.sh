#!/usr/bin/env bash
# Merges over seeds (issue 35): for each scenario, generates it without images at seeds
# FIRST..LAST, runs it with the labels front-end and the defaults (ESEIF, JCBB, decentral,
# geometric merge) and evaluates it, then prints one Markdown row per scenario and seed: merge
# records, matched pairs, wrong pairs, recall, alignments revoked and matches undone (from the
# run summary), joint ATE and the mean pose ANEES over the robots (team frame), and a total row.
# Usage: scripts/merge-table.sh OUT_DIR [FIRST LAST] [SCENARIOS...]
#   BIN the binary (default ./target/release/nekton); datasets are reused from OUT_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
out=$1
first=${2:-1} last=${3:-20}
shift $(($# < 3 ? $# : 3))
scenarios=("$@")
[[ ${#scenarios[@]} -gt 0 ]] || scenarios=(four-auvs-reuse)
bin=${BIN:-./target/release/nekton}
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp/nekton-xdg-$(id -u)}
mkdir -p "$XDG_RUNTIME_DIR" "$out"
commit=$(git rev-parse --short HEAD)
[[ -n $(git status --porcelain --untracked-files=no | head -1) ]] && commit="$commit+dirty"
echo "Measured at commit $commit with scripts/merge-table.sh (seeds $first–$last, labels front-end, $(nproc) cores)."
echo
echo "| scenario | seed | merge records | pairs | wrong | recall | revoked | matches undone | joint ATE [m] | pose ANEES mean |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
for sc in "${scenarios[@]}"; do
  for seed in $(seq "$first" "$last"); do
    ds="$out/$sc-s$seed"
    [[ -d $ds ]] || "$bin" generate "datasets/$sc.toml" --out "$ds" --no-images --seed "$seed" > /dev/null
    o="$out/run-$sc-s$seed"
    if [[ ! -f $o-rep/metrics.json ]]; then
      rm -rf "$o" "$o-rep"
      "$bin" run "$ds" --out "$o" --frontend labels > "$o.txt" 2>&1
      "$bin" eval "$ds" "$o" --out "$o-rep" > /dev/null
    fi
  done
  python3 - "$out" "$sc" "$first" "$last" <<'PY'
import json, re, sys
out, sc, first, last = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
tot = dict(records=0, pairs=0, wrong=0, revoked=0, undone=0)
recalls = []
for seed in range(first, last + 1):
    m = json.load(open(f"{out}/run-{sc}-s{seed}-rep/metrics.json"))
    r = m["runs"][m["order"][0]]
    g = r.get("merges") or {}
    text = open(f"{out}/run-{sc}-s{seed}.txt").read()
    rev = re.search(r"(\d+) alignments? withdrawn", text)
    und = re.search(r"(\d+) landmark match(?:es)? undone", text)
    rev, und = (int(rev.group(1)) if rev else 0), (int(und.group(1)) if und else 0)
    pairs = g.get("pairs", 0)
    wrong = pairs - g.get("correct_pairs", 0)
    rec = g.get("recall")
    if rec is not None:
        recalls.append(rec)
    pose = [rb["pose_nees"]["anees"] for rb in r["robots"].values()]
    j = r["joint"].get("ate_se3")
    jt = f"{j['stats']['rmse']:.4f}" if j else "—"
    recs = f"{rec:.3f}" if rec is not None else "—"
    print(f"| `{sc}` | {seed} | {g.get('merges', 0)} | {pairs} | {wrong} | {recs} | {rev} | {und} | {jt} | {sum(pose)/len(pose):.1f} |")
    for k, v in dict(records=g.get("merges", 0), pairs=pairs, wrong=wrong, revoked=rev, undone=und).items():
        tot[k] += v
mr = f"{sum(recalls)/len(recalls):.3f}" if recalls else "—"
print(f"| `{sc}` | all | {tot['records']} | {tot['pairs']} | {tot['wrong']} | {mr} (mean) | {tot['revoked']} | {tot['undone']} | | |")
PY
done
