#!/usr/bin/env bash
# Builds one libFuzzer target of tests/daemon/fuzz with clang (+ASan/UBSan) from the daemon sources
# it exercises (instrumented) and, for the gains target, the already built comand::control library
# (not instrumented), then runs it with a fixed seed and run count on a seed corpus taken from the
# shipped configuration files.
#   run_fuzz.sh BUILD_DIR TARGET RUNS    TARGET: control_protocol | daemon_config | gains_file | scenario
#   exit 0 ok, 1 crash/build error, 77 clang/libFuzzer missing
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../../.." && pwd)
build=$(cd "${1:?usage: run_fuzz.sh BUILD_DIR TARGET RUNS}" && pwd)
target=${2:?usage: run_fuzz.sh BUILD_DIR TARGET RUNS}
runs=${3:-10000}
out=$build/fuzz-daemon/$target
cxx=$(command -v clang++ || command -v clang++-14 || true)
[[ -n $cxx ]] || { echo "SKIP: clang++ not installed"; exit 77; }
probe=$(mktemp /tmp/comand_fuzz_probe.XXXXXX)
echo 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }' >"$probe.cpp"
if ! "$cxx" -fsanitize=fuzzer "$probe.cpp" -o "$probe.bin" 2>/dev/null; then
  rm -f "$probe"*
  echo "SKIP: clang++ cannot link -fsanitize=fuzzer (install libclang-rt-14-dev)"
  exit 77
fi
rm -f "$probe"*
rm -rf "$out/corpus"
mkdir -p "$out/corpus"
libs=()
case $target in
  control_protocol)
    srcs=("$repo/daemon/control_protocol.cpp")
    printf '{"cmd": "status", "id": 1}' >"$out/corpus/status"
    printf '{"cmd": "walk", "args": {"vx": 0.1, "wz": -0.2}}' >"$out/corpus/walk"
    printf '{"cmd": "gains_set", "args": {"values": {"wbc.w_sigma": 1000, "x": true}}, "id": "a"}' >"$out/corpus/gains_set"
    printf '{"cmd": "log_level", "args": {"level": "debug"}}' >"$out/corpus/log_level"
    printf '{"cmd": "gains_load", "args": {"path": "/etc/comand/g.yaml"}}' >"$out/corpus/gains_load"
    ;;
  daemon_config)
    srcs=("$repo/daemon/daemon_config.cpp")
    libs=(-lyaml-cpp)
    cp "$repo"/config/comand/*.yaml "$out/corpus/"
    ;;
  gains_file)
    srcs=("$repo/daemon/control_files.cpp" "$repo/daemon/atomic_file.cpp")
    libs=("$build/lib/libcomand_control.a" -lurdfdom_model -lconsole_bridge -lyaml-cpp)
    [[ -f $build/lib/libcomand_control.a ]] || { echo "FAIL: build comand_control first"; exit 1; }
    cp "$repo"/config/controller/*.yaml "$out/corpus/"
    printf 'wbc: {w_sigma: SECRET1}\nSECRET2: 3\n' >"$out/corpus/secret"
    ;;
  scenario)
    srcs=("$repo/daemon/daemon_config.cpp" "$repo/sim/scenario.cpp")
    libs=(-lyaml-cpp)
    cp "$repo"/config/scenarios/*.yaml "$out/corpus/"
    ;;
  *) echo "unknown target $target"; exit 1 ;;
esac
"$cxx" -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
  -I"$repo" -I/usr/include/eigen3 "$here/fuzz_$target.cpp" "${srcs[@]}" "${libs[@]}" -o "$out/fuzz_$target"
cd "$out"
"$out/fuzz_$target" -seed=1 -runs="$runs" -max_len=4096 -timeout=10 "$out/corpus"
echo "PASS: $runs fuzz inputs for $target without a crash"
