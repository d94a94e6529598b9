#!/usr/bin/env bash
# The GPU path's runtime (`--features gpu`, crates/sim/src/render/gpu.rs): a Vulkan loader and a driver.
# On a machine without a GPU, Mesa's llvmpipe (a Vulkan device on the CPU) lets the GPU tests
# run for real; with an NVIDIA/AMD/Intel driver wgpu uses that instead. Best effort: where
# the packages cannot be installed (no root, no apt), the GPU tests say so and skip.
set -uo pipefail
PKGS="libvulkan1 mesa-vulkan-drivers libegl-mesa0"
missing=""
for p in $PKGS; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup-gpu: installing$missing (Debian packages, once)"
    if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -q $missing >/tmp/unicalib-setup-gpu.log 2>&1; then
        apt-get update -q >>/tmp/unicalib-setup-gpu.log 2>&1
        DEBIAN_FRONTEND=noninteractive apt-get install -y -q $missing >>/tmp/unicalib-setup-gpu.log 2>&1 \
            || echo "setup-gpu: could not install$missing (see /tmp/unicalib-setup-gpu.log); the GPU tests will skip"
    fi
else
    echo "setup-gpu: missing$missing (install them as root for the GPU tests; they skip without)"
fi
exit 0
