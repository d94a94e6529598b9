#!/usr/bin/env bash
# Builds unicalib against the libtorch of another PyPI torch release, with the tch release made
# for it, for a machine that already has that torch installed: the binary runs there with
# LD_LIBRARY_PATH at that torch's lib/ (tools/device-cuda-check.sh). The default build needs
# torch 2.13.0's own libraries, about 1 GB with CUDA: too much to copy to a GPU machine that
# has, say, torch 2.11.0 (tch 0.24) already.
#   tools/build-against-torch.sh 2.11.0 0.24.0     # -> .deps/torch-2.11.0/unicalib
# It builds the committed HEAD. Linking needs the CUDA libraries' sonames: those of
# `make setup-cuda` (CUDA 13), which the 2.11 to 2.13 wheels share.
set -euo pipefail
if [ $# -ne 2 ]; then
  echo "usage: $0 TORCH_VERSION TCH_VERSION   (e.g. 2.11.0 0.24.0)" >&2
  exit 2
fi
version="$1"
tch="$2"
root="$(cd "$(dirname "$0")/.." && pwd)"
dir="$root/.deps/torch-$version"
py="${PYTHON:-python3}"

bash "$root/tools/setup-libtorch.sh" --cuda
mkdir -p "$dir"
if [ ! -e "$dir/w/torch/lib/libtorch_cpu.so" ]; then
  rm -rf "$dir/wheel" "$dir/w"
  "$py" -m pip download --quiet --disable-pip-version-check --no-deps "torch==$version" -d "$dir/wheel"
  unzip -q -o "$dir"/wheel/torch-"$version"-*.whl 'torch/include/*' 'torch/lib/*' -d "$dir/w"
  rm -rf "$dir/wheel"
fi
# libtorch_cuda.so finds its CUDA libraries through $ORIGIN/../../nvidia/*/lib.
ln -sfn "$root/.deps/torch-wheel/nvidia" "$dir/w/nvidia"

rm -rf "$dir/src"
mkdir -p "$dir/src"
git -C "$root" archive HEAD | tar -x -C "$dir/src"
sed -i "s/^tch = .*/tch = \"=$tch\"/" "$dir/src/Cargo.toml"
(cd "$dir/src" && LIBTORCH="$dir/w/torch" CARGO_TARGET_DIR="$dir/target" cargo build --release)
cp "$dir/target/release/unicalib" "$dir/unicalib.tmp"
mv "$dir/unicalib.tmp" "$dir/unicalib"
echo "built $dir/unicalib against torch $version (tch $tch)" >&2
