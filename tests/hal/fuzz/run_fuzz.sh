#!/usr/bin/env bash
# Builds tests/hal/fuzz/fuzz_can_decoders.cpp with clang + libFuzzer (+ASan/UBSan) from the HAL and
# drive-emulation sources it needs, then runs it briefly with a fixed seed and run count.
#   run_fuzz.sh BUILD_DIR [RUNS]      exit 0 ok, 1 crash/build error, 77 clang/libFuzzer missing
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../../.." && pwd)
build=${1:?usage: run_fuzz.sh BUILD_DIR [RUNS]}
out=$build/fuzz
runs=${2:-100000}
cxx=$(command -v clang++ || command -v clang++-14 || true)
[[ -n $cxx ]] || { echo "SKIP: clang++ not installed"; exit 77; }
echo 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }' >"/tmp/comand_fuzz_probe_$$.cpp"
if ! "$cxx" -fsanitize=fuzzer "/tmp/comand_fuzz_probe_$$.cpp" -o "/tmp/comand_fuzz_probe_$$" 2>/dev/null; then
  rm -f "/tmp/comand_fuzz_probe_$$"*
  echo "SKIP: clang++ cannot link -fsanitize=fuzzer (install libclang-rt-14-dev)"
  exit 77
fi
rm -f "/tmp/comand_fuzz_probe_$$"*
mkdir -p "$out/corpus"
srcs=("$here/fuzz_can_decoders.cpp" "$repo"/hal/can_frame.cpp "$repo"/hal/can_transport.cpp "$repo"/hal/canopen.cpp
      "$repo"/hal/cia402.cpp "$repo"/hal/protocol.cpp "$repo"/hal/socketcan.cpp "$repo"/hal/inproc_bus.cpp
      "$repo"/hal/eds.cpp "$build"/hal/eds_generic.cpp
      "$repo"/sim/drives/emulated_node.cpp "$repo"/sim/drives/joint_physics_port.cpp)
[[ -f $build/hal/eds_generic.cpp ]] || { echo "FAIL: $build/hal/eds_generic.cpp missing (configure the build first)"; exit 1; }
"$cxx" -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
  -I"$repo" "${srcs[@]}" -o "$out/fuzz_can_decoders"
# Seed corpus: a few valid frames (SDO upload request to node 5, NMT start, SYNC with counter).
printf '\x05\x06\x00\x08\x40\x41\x60\x00\x00\x00\x00\x00' >"$out/corpus/sdo_upload"
printf '\x00\x00\x00\x02\x01\x00' >"$out/corpus/nmt_start"
printf '\x80\x00\x00\x01\x07' >"$out/corpus/sync"
printf '[DeviceInfo]\nVendorNumber=0x10\n[1000]\nParameterName=x\nDataType=7\nAccessType=ro\nDefaultValue=$NODEID+0x1\n' >"$out/corpus/eds"
cd "$out"
"$out/fuzz_can_decoders" -seed=1 -runs="$runs" -max_len=512 "$out/corpus"
echo "PASS: $runs fuzz inputs without a crash"
