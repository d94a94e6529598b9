#!/usr/bin/env bash
# The extrinsic tracker's figures (issue 33, docs/results.md "Drift over time"): renders the
# drift recipes, tracks every sequence with the bundled cascade from the true starting
# extrinsic (`calibrate --track --gt`), and prints the table. Resumes: a sequence whose
# track.json exists is not tracked again.
#   tools/drift-figures.sh [val|test ...]     (default: val test)
# Extra calibrate flags (tracker settings) go in TRACK_FLAGS; OUT (default out/drift) holds
# the runs.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release/unicalib}
OUT=${OUT:-out/drift}
sets=("$@")
[ ${#sets[@]} -eq 0 ] && sets=(val test)
for set in "${sets[@]}"; do
  data=datasets/$set-drift
  "$BIN" dataset make --recipe "recipes/$set-drift.toml" --out "$data"
  for seq in "$data"/sequences/*/; do
    name=$(basename "$seq")
    out=$OUT/$set/$name
    if [ -f "$out/track.json" ]; then continue; fi
    mkdir -p "$OUT/$set"
    # shellcheck disable=SC2086
    "$BIN" calibrate --data "$seq" --gt --init 0,0,0,0,0,0 --flow model --track \
      ${TRACK_FLAGS:-} --out "$out.tmp" > "$out.log" 2>&1
    mv "$out.tmp" "$out" && mv "$out.log" "$out/calibrate.log"
    grep -E "true change|false alarms" "$out/calibrate.log" | sed "s|^|$set/$name: |"
  done
  python3 tools/drift_table.py "$OUT/$set" "$data"
done
