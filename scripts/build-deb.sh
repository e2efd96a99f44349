#!/usr/bin/env bash
# Builds the Debian package: configures BUILD_DIR (default build-deb; Release, no tests or
# benchmarks), builds the programs, libraries and man pages, and runs cpack -G DEB.
# The package lands in BUILD_DIR/comand_<version>_<arch>.deb; install it with
#   apt install ./BUILD_DIR/comand_<version>_<arch>.deb     (as root, or with sudo)
# docs/deployment.md, section 1, says what it contains and what its maintainer scripts do.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-${COMAND_DEB_BUILD_DIR:-build-deb}}
jobs=${COMAND_JOBS:-$(nproc)}
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX=/usr \
      -DCOMAND_BUILD_TESTS=OFF -DCOMAND_BUILD_BENCH=OFF
cmake --build "$build" -j "$jobs"
(cd "$build" && cpack -G DEB)
ls -l "$build"/comand_*.deb
