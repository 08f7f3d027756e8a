#!/usr/bin/env bash
# The front-end and the whole pipeline on each image effect at a stated realistic level,
# against clean water on the same trajectory (README "Seabed realism"): for each variant it
# generates the dataset with images, runs `nekton detect` (recall of whole tags, false
# detections, corner error) and `nekton run` + `nekton eval` (ATE, DA F1), with the front-end
# as it is, with --despeckle-px 1 and with --flatten-px 4, and prints one markdown row per
# variant and setting.
# Usage: scripts/effects-table.sh OUT [BIN]
set -euo pipefail
out=${1:?usage: scripts/effects-table.sh OUT [BIN]}
bin=$(realpath "${2:-target/release/nekton}")
here=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$out"
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp/nekton-xdg-$(id -u)}
mkdir -p "$XDG_RUNTIME_DIR"

# variant name, base scenario edits (sed), effects appended.
base=$here/datasets/tiny.toml
shallow='s/depth_m = 8.0/depth_m = 5.0/; s/lamp_w = 50.0/lamp_w = 0.0/; s/start = \[-3.0, -1.0, -5.5, 0.0\]/start = [-3.0, -1.0, -2.5, 0.0]/'
high='s/depth_m = 8.0/depth_m = 10.0/; s/altitude_m = 2.5/altitude_m = 4.0/; s/start = \[-3.0, -1.0, -5.5, 0.0\]/start = [-3.0, -1.0, -6.0, 0.0]/'
variant() {
  local name=$1 edit=$2 effects=$3
  sed "$edit" "$base" > "$out/$name.toml"
  printf '\n%b\n' "$effects" >> "$out/$name.toml"
}
variant clean '' ''
variant snow '' '[effects.marine_snow]\nper_litre = 2.0'
variant blur '' '[effects.motion_blur]\nexposure_ms = 30.0'
variant fouling '' '[effects.fouling]'
variant all '' '[effects.marine_snow]\nper_litre = 2.0\n[effects.motion_blur]\nexposure_ms = 30.0\n[effects.fouling]'
variant shallow-clean "$shallow" ''
variant shallow-caustics "$shallow" '[effects.caustics]'
variant high-clean "$high" ''
variant high-auto-exposure "$high" '[effects.auto_exposure]'

echo "| variant | front-end | whole tags | recall | false detections | corner RMS px | robot ATE m | DA F1 |"
echo "| --- | --- | --- | --- | --- | --- | --- | --- |"
for name in clean snow blur fouling all shallow-clean shallow-caustics high-clean high-auto-exposure; do
  "$bin" generate "$out/$name.toml" --out "$out/$name" --force > /dev/null 2>&1
  for d in 0 1 2; do
    case $d in
      0) flags=() ;;
      1) flags=(--despeckle-px 1) ;;
      2) flags=(--flatten-px 4) ;;
    esac
    "$bin" detect "$out/$name" --out "$out/$name-det$d" "${flags[@]}" --force > /dev/null 2>&1
    "$bin" run "$out/$name" --out "$out/$name-run$d" "${flags[@]}" --force > /dev/null 2>&1
    "$bin" eval "$out/$name" "$out/$name-run$d" --out "$out/$name-eval$d" > /dev/null 2>&1
    python3 - "$out" "$name" "$d" <<'EOF'
import json, sys
out, name, d = sys.argv[1:]
det = json.load(open(f"{out}/{name}-det{d}/detection.json"))["all"]
m = json.load(open(f"{out}/{name}-eval{d}/metrics.json"))["runs"]
run = m[list(m)[0]]["robots"]["auv0"]
ate = run["ate_known_start"]["rmse"]
da = run["data_association"]
f1 = next(iter(da.values()))["f1"]
fmt = lambda v, p: "-" if v is None else f"{v:.{p}f}"
setting = ["as is", "`--despeckle-px 1`", "`--flatten-px 4`"][int(d)]
print(f"| {name} | {setting} | {det['whole_tags']} | {fmt(det['recall'], 3)} | {det['false_detections']} | "
      f"{fmt(det['corner_rms_px'], 2)} | {fmt(ate, 4)} | {fmt(f1, 4)} |")
EOF
  done
done
