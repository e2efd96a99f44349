# Special daemon tests (included from tests/CMakeLists.txt inside comand_add_tests(daemon)).
#
# HIL over real kernel vcan inside the qemu VM (tests/daemon/hil_vcan_vm.sh, docs/hal.md "HIL"):
# the robot's default bus plan (classic CAN, 16 buses vcan0..15); the walk's --can-log capture is
# exported from the VM (run-vm-test.sh --export) and decoded on the host by tshark (HilCapture.*).
# test_daemon_hil_vcan starts coman-sim and comand as separate processes and drives comand with
# comanctl (stand, walk 10 s of simulated time at 0.2 m/s, stop; SIGKILL mid-walk; fault drills
# with `comanctl fault` on a comand whose configuration copy enables testing.fault_injection); the
# three programs and their libraries are packed into the initramfs. Skips (77) where qemu, the
# kernel or its CAN modules are missing, or where this kernel has vcan natively
# (test_daemon_hil_vcan then runs directly). The VM runs under TCG (no KVM): measured 187 s wall
# for the first two tests on this (loaded) machine; the fault drills add 77 s (load ~10);
# TIMEOUT leaves room for a slower host. At load 9-15 (other engineers' builds, 2 cores) the first
# two tests failed each time they ran (the first twice, the second once) on the plan copy's 2 s RPDO
# deadline (VM stalls of 0.8-2.4 s
# with the upper-body RPDO every 4th cycle at ~10 cycles/s), before any of this change's steps.
# CI runs a 2 s walk over the classic plan (its capture decoded by tshark on the host), the SIGKILL
# and the fault drills: 386 s wall at host load 8-12 (walk 181 s, SIGKILL 118 s, drills 36 s,
# tshark 11 s); -DCOMAND_HIL_CLASSIC_WALK_TEST=ON adds the 10 s classic walk (docs/hal.md "HIL").
option(COMAND_HIL_CLASSIC_WALK_TEST "daemon_hil_vcan_vm also walks 10 s over the 16-bus classic plan" OFF)
set(_hil_quick "")
if(NOT COMAND_HIL_CLASSIC_WALK_TEST)
  set(_hil_quick --no-long-walk)
endif()
if(TARGET test_daemon_hil_vcan)
  add_test(NAME daemon_hil_vcan_vm
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/daemon/hil_vcan_vm.sh ${CMAKE_BINARY_DIR}/vm-hil/export $<TARGET_FILE:test_daemon_hil_vcan> ${_hil_quick}
                   --work ${CMAKE_BINARY_DIR}/vm-hil --timeout 3000 --smp 2 --skip-if-native
                   --pack $<TARGET_FILE:comand> --pack $<TARGET_FILE:coman-sim> --pack $<TARGET_FILE:comanctl>)
  set_tests_properties(daemon_hil_vcan_vm PROPERTIES LABELS "daemon;vm" SKIP_RETURN_CODE 77 TIMEOUT 3100 RUN_SERIAL TRUE)
endif()

# The robot PC under systemd (issue 20, docs/robot-pc.md): a Debian 12 image with systemd as PID 1
# (built once per build tree into vm-systemd/base.tar by scripts/vm/build-image.sh, mmdebstrap from
# the host's Debian mirror), the project's `cmake --install` inside, booted under qemu (TCG). In it
# networkd, coman-sim.service and comand.service come up on their own; tests/daemon/systemd_vm/
# guest-test.sh checks them as an engineer would (comanctl as a comand-group user and an outsider,
# walk, gains, reload, systemctl stop while walking, the watchdog after SIGSTOP). Skips (77) only
# where qemu, the kernel, busybox-static, mmdebstrap or the Debian mirror cannot be had, or when
# not run as root. The guest's clock counts emulated instructions (qemu -icount), so a host that
# gives the VM little CPU makes the run longer but cannot make the emulated robot miss a deadline.
# That is used here (scripts/vm/systemd-test-bg.sh): daemon_systemd_robot_pc_vm_start, a fixture
# setup that ctest runs first, starts the whole run in the background at nice 19 and returns; it
# then takes the CPU the other tests leave idle (above all the second core while the four RUN_SERIAL
# VM tests run, which it barely slows: nice 19 against their nice 0). daemon_systemd_robot_pc_vm,
# RUN_SERIAL with a negative COST so that it is the very last test, raises the run to normal
# priority, waits for it and reports its result. Measured in the clean-clone CI: docs/robot-pc.md
# "Status and budget". -DCOMAND_SYSTEMD_VM_TEST=OFF leaves both out.
option(COMAND_SYSTEMD_VM_TEST "register the systemd robot-PC VM test (issue 20; ctest -L systemd)" ON)
if(COMAND_SYSTEMD_VM_TEST AND TARGET comand AND TARGET coman-sim AND TARGET comanctl)
  add_test(NAME daemon_systemd_robot_pc_vm_start
           COMMAND ${PROJECT_SOURCE_DIR}/scripts/vm/systemd-test-bg.sh start ${CMAKE_BINARY_DIR}/vm-systemd-run
                   -- --build ${CMAKE_BINARY_DIR} --timeout 2400)
  set_tests_properties(daemon_systemd_robot_pc_vm_start PROPERTIES LABELS "daemon;vm;systemd"
                       FIXTURES_SETUP systemd_robot_pc_run TIMEOUT 180)
  add_test(NAME daemon_systemd_robot_pc_vm
           COMMAND ${PROJECT_SOURCE_DIR}/scripts/vm/systemd-test-bg.sh wait ${CMAKE_BINARY_DIR}/vm-systemd-run)
  set_tests_properties(daemon_systemd_robot_pc_vm PROPERTIES LABELS "daemon;vm;systemd" SKIP_RETURN_CODE 77
                       FIXTURES_REQUIRED systemd_robot_pc_run RUN_SERIAL TRUE COST -1000 TIMEOUT 2700)
endif()

# libFuzzer smoke runs (clang + ASan/UBSan; a fixed seed and run count, not a time limit) of what
# the daemon parses from outside: control-socket request lines, the daemon configuration, gains
# files (comanctl gains load) and scenario files. Each builds its target first (~40 s on 2 busy
# cores) and runs 5000 inputs (~2-5 s). Skips (77) where clang or libFuzzer is missing.
foreach(_fuzz control_protocol daemon_config gains_file scenario)
  add_test(NAME daemon_fuzz_${_fuzz}
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/daemon/fuzz/run_fuzz.sh ${CMAKE_BINARY_DIR} ${_fuzz} 5000)
  set_tests_properties(daemon_fuzz_${_fuzz} PROPERTIES LABELS "daemon;fuzz" SKIP_RETURN_CODE 77 TIMEOUT 600)
endforeach()
