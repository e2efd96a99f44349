#!/usr/bin/env bash
# ctest daemon_hil_vcan_vm: the HIL tests (test_daemon_hil_vcan, HilVcan.*) inside the qemu VM over
# vcan0..15 (scripts/vm/run-vm-test.sh), the walk's CAN capture exported from the VM, then decoded
# on the host by tshark (HilCapture.*): CANopen, zero malformed frames, the planned PDO/SYNC rates.
#   hil_vcan_vm.sh EXPORT_DIR TEST_BINARY [run-vm-test.sh options...]
# Exit status: that of run-vm-test.sh (77 = skipped) if it did not pass, else the host check's.
set -uo pipefail
here=$(cd "$(dirname "$0")" && pwd)
export_dir=$1
test_bin=$2
shift 2
# --no-long-walk (the CI default, see tests/daemon/extra.cmake): leave out the 10 s walk over the
# classic plan; the 2 s classic walk (its capture checked below), the SIGKILL and the fault drills
# run.
filter="HilVcan.*"
if [[ ${1:-} == --no-long-walk ]]; then
  shift
  filter="HilVcan.*:-HilVcan.StandWalkTenSecondsAtPointTwoAndStopWithoutFault"
fi
"$here/../../scripts/vm/run-vm-test.sh" --export "$export_dir" "$@" -- "$test_bin:$filter"
rc=$?
((rc == 0)) || exit $rc
[[ -s $export_dir/can.log ]] || { echo "FAIL: the VM exported no can.log into $export_dir" >&2; exit 1; }
COMAND_HIL_CAPTURE_DIR=$export_dir "$test_bin" --gtest_filter='HilCapture.*' --gtest_color=no
