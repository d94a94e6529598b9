#!/usr/bin/env bash
# Installs CPU libtorch for tch 0.26 from the PyPI torch 2.13.0 wheel, idempotently.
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

if [ -f "$stamp" ] && [ -e "$lt/lib/libtorch_cpu.so" ]; then
  exit 0
fi

echo "unicalib: installing CPU libtorch 2.13.0 from the PyPI torch wheel into .deps/ (once)" >&2
py="${PYTHON:-python3}"
rm -rf "$wheel.tmp"
"$py" -m pip install --quiet --disable-pip-version-check --no-deps --target "$wheel.tmp" \
  "torch==2.13.0" "nvidia-cuda-runtime==13.0.*" "nvidia-cuda-cupti==13.0.*"
rm -rf "$wheel"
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
