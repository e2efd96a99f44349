#!/usr/bin/env bash
# Installs every Debian 12 package that comand's build, tests, benchmarks and tools need.
# Idempotent; run as root (or via sudo). Nothing else is downloaded, ever.
set -euo pipefail

if [[ $(id -u) -ne 0 ]]; then
  echo "install-deps.sh: must run as root (try: sudo $0)" >&2
  exit 1
fi

packages=(
  # toolchain
  build-essential cmake ninja-build pkg-config git clang clang-format clang-tidy
  # libraries (DESIGN.md section 2)
  libeigen3-dev
  libbullet-dev libbullet-extras-dev        # ships the BulletDynamics-float64 family
  liburdfdom-dev liburdfdom-headers-dev
  libassimp-dev                             # collision meshes (STL/OBJ/DAE) in the simulator
  libspdlog-dev libyaml-cpp-dev libcli11-dev nlohmann-json3-dev libsystemd-dev
  # tests, oracles and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
  libmujoco-dev libqhull-dev                 # dynamics oracle in tests (its CMake config needs qhull headers)
  libclang-rt-14-dev                         # libFuzzer and sanitizer runtimes for clang
  systemd                                    # systemd-analyze verify of the units (tests/daemon)
  # HIL over real kernel SocketCAN inside a small VM (tests/hal): kernel with can/vcan modules
  qemu-system-x86 linux-image-amd64 busybox-static cpio kmod can-utils iproute2
  # simulation campaigns (docs/campaigns.md): results database, plots, single-node Slurm test
  libsqlite3-dev python3 python3-matplotlib slurm-wlm munge util-linux
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]} == 0)); then
  echo "install-deps.sh: all ${#packages[@]} packages already installed"
  exit 0
fi

echo "install-deps.sh: installing ${#missing[@]} packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "install-deps.sh: done"
