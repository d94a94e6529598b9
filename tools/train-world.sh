#!/usr/bin/env bash
# The varied-world cascade's stage chain (issue 31): renders the varied world's training and
# validation data (recipes/train-world.toml, recipes/val-world.toml), then fine-tunes each of
# the ideal-world cascade's five stages (weights/ideal/) on it with the realistic camera depth
# (configs/world-1.toml ... world-5.toml; each from its own ideal-world stage's weights).
#
# A second round trains stages 1, 4 and 5 longer (configs/world-long-*.toml, 400 steps each,
# from the first round's weights); validation (datasets/val-world) chose which of the two
# rounds' weights the printed cascade uses (docs/results.md, "The varied world").
#
# Resumable: datasets skip their finished frames, a finished stage (RUNS/<stage>/
# weights.safetensors) is skipped, an unfinished one continues from its checkpoint.
#
#   tools/train-world.sh [RUNS]        # default RUNS: runs/world
#   GUIDED_ROUND=1 tools/train-world.sh   # also the guided round (image-guided depth)
#   LONGER5_ROUND=1 tools/train-world.sh  # also stage 5 for 800 steps more (not chosen)
#   IDEAL_RUNS=runs/cascade tools/train-world.sh   # from an ideal-world cascade trained by
#                                                  # tools/train-cascade.sh (make train-world)
#
# It writes RUNS/cascade.toml, the chosen cascade as a manifest (`unicalib eval --cascade
# RUNS/cascade.toml`); the bundled default (weights/cascade.toml) is these weights.
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-runs/world}"
bin=${UNICALIB:-target/release/unicalib}
if [ -z "${UNICALIB:-}" ]; then cargo build --release --quiet; fi

for recipe in train-world val-world; do
  "$bin" dataset make --recipe "recipes/$recipe.toml" --out "datasets/$recipe"
done

# stage, the ideal-world stage it starts from (weights/ideal/unicalib-<stage>.safetensors, or
# IDEAL_RUNS/<stage>/weights.safetensors)
stages=(
  "world-1 cpu-variety"
  "world-2 cpu-fine-variety"
  "world-3 cpu-finer-variety"
  "world-4 cpu-finest-variety"
  "world-5 cpu-polish-wide-phased"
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
  if [ -n "${IDEAL_RUNS:-}" ]; then init="$IDEAL_RUNS/$init/weights.safetensors"
  else init="weights/ideal/unicalib-$init.safetensors"; fi
  train_stage "$stage" "$runs/$stage" "$init"
done
for n in 1 4 5; do
  train_stage "world-long-$n" "$runs/world-long-$n" "$runs/world-$n/weights.safetensors"
done
# With LONGER5_ROUND=1, stage 5 trains 800 steps more (configs/world-longer-5.toml): better
# alone on validation (EPE 2.20 -> 1.91 px), not in the cascade (docs/log/2026-12-24.md).
if [ "${LONGER5_ROUND:-0}" = 1 ]; then
  train_stage world-longer-5 "$runs/world-longer-5" "$runs/world-long-5/weights.safetensors"
fi
# With GUIDED_ROUND=1, a further round trains every stage on image-guided camera depth
# (configs/world-guided-*.toml) from the weights the second round's cascade uses; validation
# did not prefer it (docs/results.md, "What did not help"; figures in docs/log/2026-12-24.md).
chosen=(world-long-1 world-2 world-3 world-long-4 world-long-5)
if [ "${GUIDED_ROUND:-0}" = 1 ]; then
  for n in 1 2 3 4 5; do
    train_stage "world-guided-$n" "$runs/world-guided-$n" "$runs/${chosen[$((n - 1))]}/weights.safetensors"
  done
fi

# The cascade validation chose (docs/results.md): the second round's stages 1, 4, 5, with the
# bundled manifest's passes and camera-depth settings.
manifest="$runs/cascade.toml"
{
  echo "# The world cascade trained by tools/train-world.sh (settings: weights/cascade.toml)."
  sed -n '/^passes/,/^rotation_only_passes/p' weights/cascade.toml
  for n in 1 2 3 4 5; do
    window="[960, 320]"; if [ "$n" = 5 ]; then window="[1232, 368]"; fi
    printf '\n[[stage]]\nweights = "%s/weights.safetensors"\nwindow = %s\ndownscale = 2\n' \
      "${chosen[$((n - 1))]}" "$window"
  done
} > "$manifest.tmp"
mv "$manifest.tmp" "$manifest"
echo "train-world: the cascade: --cascade $manifest"
