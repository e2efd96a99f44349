#!/usr/bin/env bash
# cmake --install into a staging prefix, then: the installed tree (programs, units generated for
# that prefix, configuration, man pages, bash completion, docs, CMake package), and a consumer
# project (tests/packaging/consumer) built against it with find_package(comand CONFIG REQUIRED).
#   install_test.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$(realpath "$1")
src=$(realpath "$2")
work=$build/packaging-test/install
rm -rf "$work"
mkdir -p "$work"
stage=$work/prefix
fail() { echo "FAIL: $*" >&2; exit 1; }

cmake --install "$build" --prefix "$stage" >"$work/install.log"
man_text() { zcat "$stage/share/man/man1/$1.1.gz" | sed 's/\\-/-/g'; }  # roff writes - as \-
tools=(comand comanctl coman-sim coman-scenario coman-model coman-qp coman-campaign rt-jitter)
for t in "${tools[@]}"; do
  [[ -x $stage/bin/$t ]] || fail "bin/$t not installed"
  [[ -s $stage/share/man/man1/$t.1.gz ]] || fail "man page share/man/man1/$t.1.gz not installed"
  page=$(man_text "$t")
  grep -q -- '--version' <<<"$page" || fail "$t.1 does not document --version"
  grep -q -- '--help' <<<"$page" || fail "$t.1 does not document --help"
  [[ -f $stage/share/bash-completion/completions/$t ]] || fail "bash completion for $t not installed"
done
page=$(man_text comanctl)
grep -q -- '--socket' <<<"$page" || fail "comanctl.1 lacks --socket"
grep -q -- '--vx' <<<"$page" || fail "comanctl.1 lacks the walk command's options"
grep -q 'Exit codes' <<<"$page" || fail "comanctl.1 lacks the exit codes"
for f in share/doc/comand/README.md share/doc/comand/copyright share/doc/comand/docs/deployment.md \
         lib/cmake/comand/comandConfig.cmake lib/cmake/comand/comandConfigVersion.cmake \
         lib/cmake/comand/comandTargets.cmake share/comand/config/comand/hil_vcan.yaml \
         lib/sysusers.d/comand.conf lib/tmpfiles.d/comand.conf \
         etc/comand/comand.yaml etc/comand/comand-robot.yaml etc/comand/coman_sim.yaml etc/comand/gains.yaml; do
  [[ -f $stage/$f ]] || fail "$f not installed"
done
# Units, tmpfiles and configuration are generated for the install prefix, not the configure one.
grep -qx "ExecStart=$stage/bin/comand --config $stage/etc/comand/comand.yaml" "$stage/lib/systemd/system/comand.service" \
  || fail "comand.service: ExecStart does not name the staged prefix: $(grep ExecStart "$stage/lib/systemd/system/comand.service")"
grep -qx "ExecStart=$stage/bin/coman-sim --config $stage/etc/comand/coman_sim.yaml" "$stage/lib/systemd/system/coman-sim.service" \
  || fail "coman-sim.service: ExecStart does not name the staged prefix"
grep -q "^d $stage/etc/comand 0775 root comand" "$stage/lib/tmpfiles.d/comand.conf" || fail "tmpfiles entry"
# The installed comand.yaml is the HIL pair of the installed coman_sim.yaml: vcan, the same bus plan.
grep -q "^bus_plan: $stage/share/comand/config/hal/coman_classic.yaml" "$stage/etc/comand/comand.yaml" || fail "comand.yaml bus plan"
grep -q "^bus_plan: $stage/share/comand/config/hal/coman_classic.yaml" "$stage/etc/comand/coman_sim.yaml" || fail "coman_sim.yaml bus plan"
grep -q "leg_01: vcan0" "$stage/etc/comand/comand.yaml" || fail "comand.yaml is not on vcan"
if grep -q "can0" <(grep '^interfaces' "$stage/etc/comand/comand.yaml" | sed 's/vcan//g'); then fail "comand.yaml pairs can0 with the simulator plan"; fi
# The installed configuration loads (files, keys, the gains file; --check would open vcan0..15,
# which this machine may lack); the robot one is refused until its real bus plan exists.
out=$("$stage/bin/comand" --print-params --config "$stage/etc/comand/comand.yaml" 2>&1) || fail "comand --print-params comand.yaml: $out"
grep -q "swing_clearance_m" <<<"$out" || fail "comand --print-params comand.yaml printed no parameters"
set +e
out=$("$stage/bin/comand" --print-params --config "$stage/etc/comand/comand-robot.yaml" 2>&1); rc=$?
set -e
[[ $rc -eq 1 ]] || fail "comand-robot.yaml: exit $rc, expected 1: $out"
grep -q "key 'bus_plan': file '$stage/etc/comand/bus_plan.yaml' does not exist" <<<"$out" \
  || fail "comand-robot.yaml refusal does not name the missing bus plan: $out"

# A consumer project.
cmake -S "$src/tests/packaging/consumer" -B "$work/consumer" -G Ninja -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_PREFIX_PATH="$stage" >"$work/consumer-configure.log" 2>&1 \
  || { cat "$work/consumer-configure.log" >&2; fail "consumer: find_package(comand CONFIG REQUIRED) failed"; }
cmake --build "$work/consumer" >"$work/consumer-build.log" 2>&1 \
  || { cat "$work/consumer-build.log" >&2; fail "consumer: build failed"; }
out=$("$work/consumer/consumer")
[[ $out =~ ^params\ [1-9][0-9]*\ status\ yes$ ]] || fail "consumer printed '$out'"
grep -q "$stage/include/comand" "$work/consumer/build.ninja" || fail "consumer does not use the staged headers"
echo "install test: ok ($out)"
rm -rf "$work"
