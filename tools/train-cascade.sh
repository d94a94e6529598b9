#!/usr/bin/env bash
# The default cascade's whole stage chain (weights/cascade.toml), as SEA-RAFT's train script
# is its stage chain: renders the training data, then trains every stage from the one before
# it (configs/<stage>.toml says what each stage is for). About 7 hours on 2 CPU cores.
#
# Resumable: datasets skip their finished frames, a finished stage (RUNS/<stage>/
# weights.safetensors) is skipped, an unfinished one continues from its checkpoint bit for bit.
#
#   tools/train-cascade.sh [RUNS]        # default RUNS: runs/cascade
#
# The result runs as `unicalib eval --flow model --weights RUNS/cpu-variety/weights.safetensors
# --refine-weights RUNS/cpu-fine-variety/weights.safetensors ...` (printed at the end), or as
# the default once its weights are copied into weights/ under the manifest's names.
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-runs/cascade}"
cargo build --release --quiet
bin=target/release/unicalib

for recipe in train-cpu train-vlp16 train-cpu-phased; do
  "$bin" dataset make --recipe "recipes/$recipe.toml" --out "datasets/$recipe"
done

# stage, the stage it starts from (- for none), its training data
stages=(
  "cpu                    -                  train-cpu"
  "cpu-variety            cpu                train-cpu,train-vlp16"
  "cpu-fine               cpu                train-cpu"
  "cpu-fine-variety       cpu-fine           train-cpu,train-vlp16"
  "cpu-finer              cpu-fine           train-cpu"
  "cpu-finer-variety      cpu-finer          train-cpu,train-vlp16"
  "cpu-finest             cpu-finer          train-cpu"
  "cpu-finest-variety     cpu-finest         train-cpu,train-vlp16"
  "cpu-polish             cpu-finest         train-cpu"
  "cpu-polish-mix         cpu-polish         train-cpu"
  "cpu-polish-wide        cpu-polish-mix     train-cpu"
  "cpu-polish-wide-phased cpu-polish-wide    train-cpu-phased"
)
for line in "${stages[@]}"; do
  read -r stage init data <<< "$line"
  out="$runs/$stage"
  if [ -f "$out/weights.safetensors" ]; then
    echo "train-cascade: $stage done ($out/weights.safetensors)"
    continue
  fi
  args=(--config "$stage" --out "$out")
  for d in ${data//,/ }; do args+=(--data "datasets/$d"); done
  if [ "$init" != "-" ]; then args+=(--init "$runs/$init/weights.safetensors"); fi
  if [ -f "$out/checkpoint.safetensors" ]; then args+=(--resume); fi
  echo "train-cascade: $bin train ${args[*]}"
  "$bin" train "${args[@]}"
done

echo "train-cascade: the cascade, coarse first:"
echo "  --weights $runs/cpu-variety/weights.safetensors \\"
for stage in cpu-fine-variety cpu-finer-variety cpu-finest-variety; do
  echo "  --refine-weights $runs/$stage/weights.safetensors \\"
done
echo "  --refine-weights $runs/cpu-polish-wide-phased/weights.safetensors --passes 7"
