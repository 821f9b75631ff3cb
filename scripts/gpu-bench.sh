#!/usr/bin/env bash
# GPU benchmark for a machine with an NVIDIA GPU and no network. It runs a release binary
# built elsewhere and prints one table: adapter, precision, steps·instances/s, points/s for
# 10^3 to 10^6 instances of the 8-ball Hertz rotor.
#
# Usage (from the repository root, after `cargo build --release` on a build machine):
#   scripts/gpu-bench.sh [path/to/sweep-gpu] [revolutions]
# If the machine has no Vulkan loader (`ldconfig -p | grep libvulkan` prints nothing), put the
# Debian packages libvulkan1 (and libegl1 libglvnd0 ...) as .deb files in .gl/ first
# (`apt-get download libvulkan1` on a machine with the same architecture); they are unpacked
# here. NVIDIA's ICD is looked for in the usual places and in /usr/local/nvidia.
set -euo pipefail
bin=${1:-target/release/sweep-gpu}
revs=${2:-8}
if ! ldconfig -p | grep -q 'libvulkan.so.1 '; then
  if compgen -G ".gl/*.deb" >/dev/null; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
  else
    echo "no Vulkan loader and no .gl/*.deb to unpack: see the comment at the top" >&2
    exit 2
  fi
fi
if [ -z "${VK_DRIVER_FILES:-}" ] && [ -e /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ] \
   && [ ! -e /usr/share/vulkan/icd.d/nvidia_icd.json ] && [ ! -e /etc/vulkan/icd.d/nvidia_icd.json ]; then
  export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
fi
export WGPU_ADAPTER_NAME=${WGPU_ADAPTER_NAME:-NVIDIA}
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,driver_version,clocks.max.sm --format=csv,noheader || true
"$bin" info
"$bin" bench --backend gpu --instances 1000,10000,100000,1000000 --revs "$revs"
