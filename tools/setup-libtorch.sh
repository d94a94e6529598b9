#!/usr/bin/env bash
# Installs CPU libtorch for tch 0.26 from the PyPI torch 2.13.0 wheel, idempotently.
# With --cuda it also installs the wheel's CUDA 13 runtime libraries (cuBLAS, cuDNN, NCCL, ...,
# about 3 GB), so that a build with LIBTORCH=.deps/torch-wheel/torch links libtorch_cuda.so
# (`make build-cuda`; `--device cuda` then works on a machine with an NVIDIA driver).
#
# Layout (all git-ignored, under .deps/):
#   .deps/torch-wheel/   the wheel's files (torch/include, torch/lib, nvidia/cu13/lib)
#   .deps/libtorch/      what LIBTORCH points at: include/ and a lib/ holding only the CPU
#                        libraries (torch-sys links every CUDA library it finds in lib/).
# The binary's rpath points at the wheel's real torch/lib (see build.rs), because
# libtorch_cpu.so finds libcudart/libcupti through its own $ORIGIN-relative rpath.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
wheel="$root/.deps/torch-wheel"
lt="$root/.deps/libtorch"
stamp="$root/.deps/.libtorch-2.13.0.ok"
cuda_stamp="$root/.deps/.libtorch-cuda-2.13.0.ok"
py="${PYTHON:-python3}"

# The CUDA libraries torch 2.13.0's wheel declares (its METADATA's Requires-Dist), installed
# beside torch/ so that libtorch_cuda.so's $ORIGIN/../../nvidia/*/lib rpath finds them.
install_cuda() {
  if [ -f "$cuda_stamp" ]; then
    return 0
  fi
  echo "unicalib: installing the CUDA 13 libraries for libtorch 2.13.0 into .deps/ (once, about 3 GB)" >&2
  local tmp="$root/.deps/cuda-wheels.tmp"
  rm -rf "$tmp"
  "$py" -m pip install --quiet --disable-pip-version-check --target "$tmp" \
    "cuda-toolkit[cublas,cudart,cufft,cufile,cupti,curand,cusolver,cusparse,nvjitlink,nvrtc,nvtx]==13.0.3" \
    "nvidia-cudnn-cu13==9.20.0.48" "nvidia-cusparselt-cu13==0.8.1" \
    "nvidia-nccl-cu13==2.29.7" "nvidia-nvshmem-cu13==3.4.5"
  # Merge into the wheel's nvidia/ tree; the CPU install's own files stay as they are.
  mkdir -p "$wheel/nvidia"
  cp -a -n "$tmp/nvidia/." "$wheel/nvidia/"
  rm -rf "$tmp"
  touch "$cuda_stamp"
  echo "unicalib: CUDA libraries ready; build with: make build-cuda" >&2
}

install_cpu() {
  echo "unicalib: installing CPU libtorch 2.13.0 from the PyPI torch wheel into .deps/ (once)" >&2
  rm -rf "$wheel.tmp"
  "$py" -m pip install --quiet --disable-pip-version-check --no-deps --target "$wheel.tmp" \
    "torch==2.13.0" "nvidia-cuda-runtime==13.0.*" "nvidia-cuda-cupti==13.0.*"
  rm -rf "$wheel" "$cuda_stamp"
  mv "$wheel.tmp" "$wheel"

  rm -rf "$lt"
  mkdir -p "$lt/lib"
  ln -s "$wheel/torch/include" "$lt/include"
  for f in libtorch_cpu.so libtorch.so libc10.so; do
    ln -s "$wheel/torch/lib/$f" "$lt/lib/$f"
  done
  for f in "$wheel"/torch/lib/libgomp*.so*; do
    [ -e "$f" ] && ln -s "$f" "$lt/lib/$(basename "$f")"
  done
  touch "$stamp"
  echo "unicalib: libtorch ready at $lt" >&2
}

if [ ! -f "$stamp" ] || [ ! -e "$lt/lib/libtorch_cpu.so" ]; then
  install_cpu
fi
if [ "${1:-}" = "--cuda" ]; then
  install_cuda
fi
