#!/usr/bin/env bash
# Installs, with apt, the system packages that Nekton's crates build and run against.
# Idempotent: prints nothing and changes nothing when everything is present.
#   - OpenCV 4.6 dev + contrib (aruco) for the `opencv` crate, plus clang/libclang for its binding generator
#   - pkg-config
#   - Mesa's Vulkan drivers (lavapipe) and the Vulkan loader, so wgpu finds a CPU adapter without a GPU
# The AprilTag C library is NOT installed: the apriltag-sys crate builds its bundled sources
# (APRILTAG_SYS_METHOD=raw,static in .cargo/config.toml) because linking Debian's libapriltag 3.3 fails.
set -euo pipefail

packages=(
  pkg-config
  clang
  libclang-dev
  libopencv-dev
  libopencv-contrib-dev
  mesa-vulkan-drivers
  libvulkan1
  libvulkan-dev
  vulkan-tools
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]} == 0)); then
  exit 0
fi

if [[ $(id -u) -ne 0 ]]; then
  sudo=sudo
else
  sudo=
fi

echo "install-deps: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-deps: done" >&2
