#!/usr/bin/env bash
# Accuracy of two nekton binaries on the same data: generates tiny, two-auvs and
# four-auvs-reuse without images (once, with the first binary), runs each binary with the
# labels front-end and the defaults (JCBB, ESEIF, decentral), evaluates both in one report and
# prints a Markdown table of joint ATE, DA F1, map RMSE and run wall time per scenario.
# Usage: scripts/compare-accuracy.sh OLD_BIN NEW_BIN OUT_DIR [BACKEND]
set -euo pipefail
old=$1 new=$2 out=$3 backend=${4:-eseif}
mkdir -p "$out"
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp/nekton-xdg-$(id -u)}
mkdir -p "$XDG_RUNTIME_DIR"
echo "| scenario ($backend, labels) | joint ATE (SE(3) fit) old → new [m] | DA F1 old → new | map RMSE old → new [m] | wall old → new [s] |"
echo "| --- | --- | --- | --- | --- |"
for sc in tiny two-auvs four-auvs-reuse; do
  ds="$out/$sc"
  [[ -d $ds ]] || "$old" generate "datasets/$sc.toml" --out "$ds" --no-images > /dev/null
  for which in old new; do
    bin=${!which}
    rm -rf "$out/$sc-$which"
    s=$(date +%s%N)
    "$bin" run "$ds" --out "$out/$sc-$which" --frontend labels --backend "$backend" > "$out/$sc-$which.txt"
    e=$(date +%s%N)
    echo "$(( (e - s) / 1000000 ))" > "$out/$sc-$which.wall"
  done
  rm -rf "$out/$sc-report"
  "$new" eval "$ds" "$out/$sc-old" "$out/$sc-new" --out "$out/$sc-report" > /dev/null
  python3 - "$out" "$sc" <<'PY'
import json, sys
out, sc = sys.argv[1], sys.argv[2]
m = json.load(open(f"{out}/{sc}-report/metrics.json"))
old, new = m["order"]
def get(run, *path):
    v = m["runs"][run]
    for p in path:
        v = v.get(p) if isinstance(v, dict) else None
    return v
def pair(*path, fmt="{:.4f}"):
    a, b = get(old, *path), get(new, *path)
    f = lambda v: "—" if v is None else fmt.format(v)
    return f"{f(a)} → {f(b)}"
wall = lambda w: int(open(f"{out}/{sc}-{w}.wall").read()) / 1000
print(f"| {sc} | {pair('joint', 'ate_se3', 'stats', 'rmse')} | "
      f"{pair('joint', 'data_association', 'f1')} | {pair('map', 'rmse_se3_m')} | "
      f"{wall('old'):.1f} → {wall('new'):.1f} |")
PY
done
