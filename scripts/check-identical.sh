#!/usr/bin/env bash
# Behaviour check for refactors: runs one nekton binary through generate (tiny with images,
# two-auvs and four-auvs-reuse without), detect, run (apriltag on tiny; labels with every
# back-end, mode and merge method on the others) and eval, into OUT_DIR. Run it with the binary
# before and after a change, then `scripts/check-identical.sh --diff A B` compares the two trees
# byte for byte, leaving out what measures wall time (timing.json, timing.csv's *_ms columns)
# and the report's timing plot.
# Usage: scripts/check-identical.sh BIN OUT_DIR | scripts/check-identical.sh --diff A B
set -euo pipefail
if [[ ${1:-} == --diff ]]; then
  a=$2 b=$3
  status=0
  # Every file but those that hold wall times must be the same, once each tree's own path in
  # it (the report names its RESULTS and dataset) is written as OUT.
  while IFS= read -r line; do
    [[ $line =~ ^Files\ (.*)\ and\ (.*)\ differ$ ]] || { echo "$line"; status=1; continue; }
    fa=${BASH_REMATCH[1]} fb=${BASH_REMATCH[2]}
    if ! cmp -s <(sed "s|$a|OUT|g" "$fa") <(sed "s|$b|OUT|g" "$fb"); then
      echo "differ: ${fa#"$a"/}"
      status=1
    fi
  done < <(diff -r -q -x timing.json -x timing.csv -x 'timing*.png' "$a" "$b")
  # timing.csv: the timestamp and map-size columns are deterministic, the *_ms ones are not.
  while IFS= read -r f; do
    rel=${f#"$a"/}
    if ! cmp -s <(cut -d, -f1,5,6 "$f") <(cut -d, -f1,5,6 "$b/$rel"); then
      echo "differ: $rel (timestamp, landmarks, active)"
      status=1
    fi
  done < <(find "$a" -name timing.csv)
  [[ $status == 0 ]] && echo "identical (except wall times)"
  exit $status
fi
bin=$(realpath "$1") out=$2
mkdir -p "$out"
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp/nekton-xdg-$(id -u)}
mkdir -p "$XDG_RUNTIME_DIR"
log=$out/commands.log
: > "$log"
step() { echo "+ nekton ${*:2}" >> "$log"; "$@" >> "$log" 2>&1; }
step "$bin" generate datasets/tiny.toml --out "$out/tiny" --force
step "$bin" generate datasets/two-auvs.toml --out "$out/two-auvs" --no-images --force
step "$bin" generate datasets/four-auvs-reuse.toml --out "$out/four" --no-images --force
step "$bin" detect "$out/tiny" --out "$out/tiny-detect" --force
step "$bin" run "$out/tiny" --out "$out/tiny-apriltag" --force
step "$bin" run "$out/tiny" --out "$out/tiny-roi" --roi --force
for backend in seif eseif ekf; do
  step "$bin" run "$out/two-auvs" --out "$out/two-$backend" --frontend labels --backend "$backend" --force
done
step "$bin" run "$out/two-auvs" --out "$out/two-central" --frontend labels --mode central --force
step "$bin" run "$out/two-auvs" --out "$out/two-alone" --frontend labels --mode alone --association nn --force
step "$bin" run "$out/four" --out "$out/four-seif" --frontend labels --force
step "$bin" run "$out/four" --out "$out/four-id" --frontend labels --merge id --association id --corrupt-rate 0.1 --force
step "$bin" run "$out/four" --out "$out/four-known" --frontend labels --known-initial-poses --backend eseif --force
step "$bin" eval "$out/tiny" "$out/tiny-apriltag" "$out/tiny-roi" --out "$out/tiny-report"
step "$bin" eval "$out/two-auvs" "$out/two-seif" "$out/two-central" --out "$out/two-report"
step "$bin" eval "$out/four" "$out/four-seif" "$out/four-id" --out "$out/four-report"
# What a user sees on a bad input: the message and the exit code.
set +e
"$bin" run "$out/nowhere" --out "$out/x" > "$out/bad-dataset.txt" 2>&1; echo "exit $?" >> "$out/bad-dataset.txt"
"$bin" run "$out/tiny" --out "$out/tiny-apriltag" > "$out/exists.txt" 2>&1; echo "exit $?" >> "$out/exists.txt"
set -e
# The run summaries printed (their wall-time figures aside).
grep -v -E 'after [0-9.]+ s|wall' "$log" | sed "s|$out|OUT|g" > "$out/commands.txt"
rm "$log"
echo "$out: done"
