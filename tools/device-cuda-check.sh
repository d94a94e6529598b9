#!/usr/bin/env bash
# The CUDA path end to end on a machine with an NVIDIA GPU, from the repository root: libtorch
# sees the device, the network's forward on it (both configs), the selftest on it beside the
# same selftest on the CPU, and training steps of the `tiny` and `paper` configs on it.
#   tools/device-cuda-check.sh [BINARY] [OUT]
# BINARY defaults to target-cuda/release/unicalib (`make build-cuda`); with a binary from
# tools/build-against-torch.sh, TORCH_LIB (default: the lib/ of python3's torch) is put on
# LD_LIBRARY_PATH. Exits non-zero, saying why, where there is no CUDA device.
set -euo pipefail
bin="${1:-target-cuda/release/unicalib}"
out="${2:-out/device-cuda-check}"
if [ -z "${TORCH_LIB:-}" ] && [ "$bin" != "target-cuda/release/unicalib" ]; then
  TORCH_LIB="$(python3 -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')"
fi
if [ -n "${TORCH_LIB:-}" ]; then
  export LD_LIBRARY_PATH="$TORCH_LIB${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
fi
mkdir -p "$out"
step() { echo "== $*" >&2; }

step doctor
"$bin" doctor | tee "$out/doctor.txt"
if ! grep -q "CUDA: in this build" "$out/doctor.txt" || grep -q " 0 device(s)" "$out/doctor.txt"; then
  echo "device-cuda-check: no CUDA device that this libtorch can use (see $out/doctor.txt)" >&2
  exit 1
fi

step "bench network on cuda and cpu"
"$bin" bench network --configs cpu,paper --reps 10 --device cuda > "$out/bench-network-cuda.json"
"$bin" bench network --configs cpu,paper --reps 3 > "$out/bench-network-cpu.json"
cat "$out/bench-network-cuda.json"

step "selftest on cuda, then on cpu"
"$bin" selftest --device cuda --out "$out/selftest-cuda" | tee "$out/selftest-cuda.txt"
"$bin" selftest --out "$out/selftest-cpu" | tee "$out/selftest-cpu.txt"

step "training steps on cuda"
seq="$out/seq"
rm -rf "$seq" "$out/train-tiny" "$out/train-paper"
"$bin" render --scene scenes/urban.gltf --frames 4 --out "$seq" > /dev/null
"$bin" train --config tiny --data "$seq" --val "$seq" --out "$out/train-tiny" --stop-after 2 --device cuda
"$bin" train --config paper --data "$seq" --val "$seq" --out "$out/train-paper" --stop-after 3 --device cuda
"$bin" train --config tiny --data "$seq" --val "$seq" --out "$out/train-tiny" --resume --device cuda
echo "device-cuda-check: done; results in $out" >&2
