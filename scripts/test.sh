#!/usr/bin/env bash
# Configures, builds and runs the whole test suite (the README's test command; .ci/run runs it too).
#
# The robot-PC systemd test's base image (scripts/vm/build-image.sh: mmdebstrap from the Debian
# mirror, ~6 min wall, most of it waiting on the network) needs only comand, coman-sim and
# comanctl: those are built first and the image is built beside the rest of the compile, so the
# test's VM starts with the suite instead of after the download (docs/testing.md "CI time").
set -euo pipefail
cd "$(dirname "$0")/.."
build=${COMAND_BUILD_DIR:-build}
jobs=${COMAND_JOBS:-$(nproc)}
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release
image_pid=""
# Only where the test is registered (COMAND_SYSTEMD_VM_TEST and the three programs configured)
# and could build its image (root, mmdebstrap).
if [[ $(ctest --test-dir "$build" -N -R '^daemon_systemd_robot_pc_vm_start$' | tail -n 1) == "Total Tests: 1" ]] &&
   [[ $(id -u) -eq 0 ]] && command -v mmdebstrap >/dev/null; then
  cmake --build "$build" -j "$jobs" --target comand coman-sim comanctl
  mkdir -p "$build/vm-systemd"
  # Failure or a skip here is not reported: the test itself calls build-image.sh again (it waits
  # for this one on the image's lock) and reports whatever that says. nice 10: the compile first;
  # the image's ~70 s of CPU (unpacking, dpkg) fit beside it, the download needs none.
  nice -n 10 scripts/vm/build-image.sh --out "$build/vm-systemd" -- "$build/bin/comand" "$build/bin/coman-sim" "$build/bin/comanctl" \
    >"$build/vm-systemd/prebuild.log" 2>&1 </dev/null &
  image_pid=$!
  echo "test.sh: building the robot-PC test's base image in the background (pid $image_pid, $build/vm-systemd/prebuild.log)"
fi
rc=0
cmake --build "$build" -j "$jobs" || rc=$?
if ((rc != 0)); then
  [[ -z $image_pid ]] || wait "$image_pid" || true
  exit "$rc"
fi
ctest --test-dir "$build" --output-on-failure -j "$jobs" --timeout 900 || rc=$?
if [[ -n $image_pid ]]; then
  wait "$image_pid" || true
  echo "test.sh: base image: $(tail -n 1 "$build/vm-systemd/prebuild.log")"
fi
exit "$rc"
