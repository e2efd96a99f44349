#!/usr/bin/env bash
# Installs every Debian 12 package that comand's build, tests, benchmarks and tools need.
# Idempotent; run as root, or with sudo. Nothing else is downloaded, ever.
set -euo pipefail

if [[ $(id -u) -ne 0 ]]; then
  echo "install-deps.sh: must run as root, or with sudo ($0)" >&2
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
  # packaging (tests/packaging): man pages from --help, the .deb (cpack, dpkg-deb, dpkg-shlibdeps)
  help2man dpkg-dev init-system-helpers
  # HIL over real kernel SocketCAN inside a small VM (tests/hal): kernel with can/vcan modules
  qemu-system-x86 linux-image-amd64 busybox-static cpio kmod can-utils iproute2
  # the robot PC under systemd in that VM (scripts/vm/run-systemd-test.sh): a Debian 12 root file
  # system made by mmdebstrap from the Debian mirror, packed into ext4 by mke2fs
  mmdebstrap e2fsprogs
  # independent CANopen decoder of captured traffic (tests/hal/e2e/test_capture.cpp)
  tshark
  # simulation campaigns (docs/campaigns.md): results database, plots, single-node Slurm test
  libsqlite3-dev python3 python3-matplotlib slurm-wlm munge util-linux
  # live view (docs/viewer.md): Boost.Beast server; headless chromium for the browser tests
  libboost-dev chromium
)
# Node.js for the page's npm packages (web/package-lock.json) and the browser tests: Debian's
# nodejs and npm unless a node with npm is already installed.
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  packages+=(nodejs npm)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]} == 0)); then
  echo "install-deps.sh: all ${#packages[@]} packages already installed"
else
  echo "install-deps.sh: installing ${#missing[@]} packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  # tshark's wireshark-common asks whether non-root users may capture: no.
  echo "wireshark-common wireshark-common/install-setuid boolean false" | debconf-set-selections
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The page's JavaScript (three.js, urdf-loader, uPlot) and the test clients, exactly as locked in
# web/package-lock.json, into web/node_modules (served by comand, installed with it).
web="$(cd "$(dirname "$0")/.." && pwd)/web"
if [[ -f "$web/package-lock.json" ]]; then
  if ! cmp -s "$web/package-lock.json" "$web/node_modules/.comand-lock" 2>/dev/null; then
    echo "install-deps.sh: npm ci in $web"
    (cd "$web" && npm ci --no-audit --no-fund --loglevel=error)
    cp "$web/package-lock.json" "$web/node_modules/.comand-lock"
  else
    echo "install-deps.sh: web/node_modules matches web/package-lock.json"
  fi
fi
echo "install-deps.sh: done"
