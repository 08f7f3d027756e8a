#!/usr/bin/env bash
# Regenerates README.md's "Real data" table: imports an MR.CLAM dataset directory (the
# project's copy of dataset 6 is ../shared/data/mrclam6; the others are at the dataset's page),
# runs every row's mode and back-end, evaluates each, and prints the Markdown table stamped with
# the commit. Takes about a minute for dataset 6 on 2 cores after the release build; wall times
# vary from run to run, everything else is deterministic.
# Usage: scripts/real-data-table.sh MRCLAM_DIR [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
src=${1:?usage: scripts/real-data-table.sh MRCLAM_DIR [OUT_DIR]}
out=${2:-out/real-data}
commit=$(git rev-parse --short HEAD)
[[ -n $(git status --porcelain --untracked-files=no | head -1) ]] && commit="$commit+dirty"
bin=./target/release/nekton
make --quiet build >&2
rm -rf "$out"
mkdir -p "$out"
$bin import mrclam "$src" --out "$out/dataset" > "$out/import.txt"

echo "Measured at commit $commit with scripts/real-data-table.sh ($(nproc) cores, release build)."
echo
echo '| mode (back-end) | ATE per robot (mean) | joint, SE(3) fit | pose ANEES | landmark ANEES | map RMSE | DA precision / recall | merges (pairs, precision) | bytes | wall |'
echo '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |'
while IFS='|' read -r name label args; do
  $bin run "$out/dataset" --out "$out/$name" $args > "$out/$name.log" 2>&1
  $bin eval "$out/dataset" "$out/$name" --out "$out/$name-report" > /dev/null
  python3 - "$label" "$out/$name-report/metrics.json" "$out/$name/timing.json" <<'PY'
import json, sys
label, metrics, timing = sys.argv[1:4]
m = json.load(open(metrics)); r = list(m["runs"].values())[0]; t = json.load(open(timing))
robots = r["robots"]; names = sorted(robots)
ate = [robots[k]["ate_known_start"]["rmse"] for k in names]
anees = [robots[k]["pose_nees"]["anees"] for k in names]
joint, mp, mg = r["joint"], r["map"], r["merges"]
team = len({robots[k]["frame_of"] for k in names}) == 1
def n(x, d):
    return f"{x:.{d}f}"
def rng(v):
    lo, hi = min(v), max(v)
    d = lambda x: 1 if x >= 10 else (2 if x < 1 else 1)
    return f"{n(lo, d(lo))} – {n(hi, d(hi))}"
landmarks = mp["landmarks"]
cells = [
    label,
    f"{n(min(ate), 2)} – {n(max(ate), 2)} ({n(sum(ate) / len(ate), 2)})",
    n(joint["ate_se3"]["stats"]["rmse"], 3) if team and joint["ate_se3"] else "—",
    rng(anees),
    n(mp["landmark_nees"]["anees"], 1) if mp["landmark_nees"] else "—",
    (n(mp["rmse_se3_m"], 3) + ("" if team else f" ({landmarks} landmarks)")) if landmarks else "—",
    f"{n(joint['data_association']['precision'], 3)} / {n(joint['data_association']['recall'], 3)}"
    if landmarks else "—",
    f"{mg['merges']} ({mg['pairs']}, {n(mg['precision'], 3)})" if mg["pairs"] else "—",
    f"{r['comm']['bytes_sent']:,}".replace(",", " "),
    f"{t['run']['wall_s']:.1f} s",
]
print("| " + " | ".join(cells) + " |")
PY
done <<'RUNS'
dead-reckoning|dead reckoning|--mode dead-reckoning
alone|alone (ESEIF, default)|--mode alone
alone-seif|alone (SEIF)|--mode alone --backend seif
alone-ekf|alone (EKF)|--mode alone --backend ekf
decentral|decentral (ESEIF, default)|--mode decentral
decentral-seif|decentral (SEIF)|--mode decentral --backend seif
decentral-ekf|decentral (EKF)|--mode decentral --backend ekf
decentral-known|decentral, known starts (SEIF)|--mode decentral --backend seif --known-initial-poses
decentral-ekf-known|decentral, known starts (EKF)|--mode decentral --backend ekf --known-initial-poses
central|central (joint EKF, known starts)|--mode central
central-r2r|central + robot-to-robot readings|--mode central --robot-readings
RUNS
