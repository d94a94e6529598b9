#!/usr/bin/env bash
# The varied-world cascade's stage chain (issue 31): renders the varied world's training and
# validation data (recipes/train-world.toml, recipes/val-world.toml), then fine-tunes each of
# the default cascade's five stages on it with the realistic camera depth
# (configs/world-1.toml ... world-5.toml; each from its own bundled stage's weights).
#
# A second round trains stages 1, 4 and 5 longer (configs/world-long-*.toml, 400 steps each,
# from the first round's weights); validation (datasets/val-world) chose which of the two
# rounds' weights the printed cascade uses (docs/results.md, "The varied world").
#
# Resumable: datasets skip their finished frames, a finished stage (RUNS/<stage>/
# weights.safetensors) is skipped, an unfinished one continues from its checkpoint.
#
#   tools/train-world.sh [RUNS]        # default RUNS: runs/world
#   GUIDED_ROUND=1 tools/train-world.sh   # also the third round (image-guided depth)
#
# The cascade it makes runs with the flags printed at the end (unicalib eval / selftest).
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-runs/world}"
bin=${UNICALIB:-target/release/unicalib}
if [ -z "${UNICALIB:-}" ]; then cargo build --release --quiet; fi

for recipe in train-world val-world; do
  "$bin" dataset make --recipe "recipes/$recipe.toml" --out "datasets/$recipe"
done

# stage, the bundled weights it starts from
stages=(
  "world-1 unicalib-cpu-variety"
  "world-2 unicalib-cpu-fine-variety"
  "world-3 unicalib-cpu-finer-variety"
  "world-4 unicalib-cpu-finest-variety"
  "world-5 unicalib-cpu-polish-wide-phased"
)
train_stage() { # config, output folder, initial weights
  local config=$1 out=$2 init=$3
  if [ -f "$out/weights.safetensors" ]; then
    echo "train-world: $(basename "$out") done ($out/weights.safetensors)"
    return
  fi
  local args=(--config "$config" --out "$out" --data datasets/train-world --val datasets/val-world
              --init "$init")
  if [ -f "$out/checkpoint.safetensors" ]; then args+=(--resume); fi
  echo "train-world: $bin train ${args[*]}"
  "$bin" train "${args[@]}"
}
for line in "${stages[@]}"; do
  read -r stage init <<< "$line"
  train_stage "$stage" "$runs/$stage" "weights/$init.safetensors"
done
for n in 1 4 5; do
  train_stage "world-long-$n" "$runs/world-long-$n" "$runs/world-$n/weights.safetensors"
done
# With GUIDED_ROUND=1, a third round trains every stage on image-guided camera depth
# (configs/world-guided-*.toml) from the weights the second round's cascade uses; validation
# did not prefer it (docs/results.md, "What did not help"; figures in docs/log/2026-12-24.md).
if [ "${GUIDED_ROUND:-0}" = 1 ]; then
  chosen=(world-long-1 world-2 world-3 world-long-4 world-long-5)
  for n in 1 2 3 4 5; do
    train_stage "world-guided-$n" "$runs/world-guided-$n" "$runs/${chosen[$((n - 1))]}/weights.safetensors"
  done
fi

# The cascade validation chose (docs/results.md): the second round's stages 1, 4, 5.
echo "train-world: the cascade, coarse first:"
echo "  --weights $runs/world-long-1/weights.safetensors \\"
echo "  --refine-weights $runs/world-2/weights.safetensors \\"
echo "  --refine-weights $runs/world-3/weights.safetensors \\"
echo "  --refine-weights $runs/world-long-4/weights.safetensors \\"
echo "  --refine-weights $runs/world-long-5/weights.safetensors --passes 7"
