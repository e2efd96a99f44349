#!/usr/bin/env bash
# Quick start, command 1 (as root, or with sudo): install dependencies, build, and run the main job: comand on
# the simulated COMAN, commanded through comanctl (scripts/demo.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ $(id -u) -eq 0 ]]; then
  bash scripts/install-deps.sh
elif command -v sudo >/dev/null; then
  sudo bash scripts/install-deps.sh
else
  echo "quickstart.sh: installing the Debian packages needs root: run it as root, or with sudo" >&2
  exit 1
fi
build=${COMAND_BUILD_DIR:-build}
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j "$(nproc)"
"$build/bin/coman-model" info config/robots/coman/coman.urdf --robot config/robots/coman/robot.yaml | tail -n 3
mkdir -p /tmp/comand
exec bash scripts/demo.sh "$build"
