#!/usr/bin/env bash
# The learned camera depth's training chain (the bundled weights/mono-depth.safetensors):
# renders its data (recipes/depth-train.toml, recipes/depth-val.toml), runs the first phase
# (the default config, stopped after 1500 steps at the peak learning rate) and the second
# (configs/depth/anneal.toml from the first's checkpoint). About 25 minutes on 2 cores.
# Resumable: datasets skip their finished frames, each phase continues from its checkpoint.
#
#   tools/train-depth.sh [RUNS]        # default RUNS: runs; the weights: RUNS/depth-anneal/weights.safetensors
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-runs}"
bin=${UNICALIB:-target/release/unicalib}
if [ -z "${UNICALIB:-}" ]; then cargo build --release --quiet; fi
for recipe in depth-train depth-val; do
  "$bin" dataset make --recipe "recipes/$recipe.toml" --out "datasets/$recipe"
done
data=(--data datasets/depth-train --val datasets/depth-val)
first="$runs/depth"
# The first phase ends at step 1500 of its schedule; --stop-after counts this invocation's steps.
done_steps=0
if [ -f "$first/train.csv" ]; then done_steps=$(($(wc -l < "$first/train.csv") - 1)); fi
if [ "$done_steps" -lt 1500 ]; then
  "$bin" train-depth --config default "${data[@]}" --out "$first" --resume --stop-after $((1500 - done_steps))
fi
"$bin" train-depth --config configs/depth/anneal.toml --init "$first/checkpoint.safetensors" \
  "${data[@]}" --out "$runs/depth-anneal" --resume
echo "train-depth: weights in $runs/depth-anneal/weights.safetensors"
