#!/usr/bin/env bash
# The robot PC in a VM (docs/robot-pc.md): boots a small Debian 12 with systemd as PID 1 and the
# project's install inside under qemu (TCG is enough), lets systemd-networkd, coman-sim.service and
# comand.service come up on their own, runs the engineer's checks of tests/daemon/systemd_vm/
# guest-test.sh inside, and asserts on their results, which leave the VM on its second serial port.
#
#   run-systemd-test.sh --build BUILD_DIR [--work DIR] [--install cmake|deb:FILE] [--timeout S] [--smp N]
#                       [--clock icount|host]
#
# The base root file system is built once per build tree by scripts/vm/build-image.sh (mmdebstrap
# from the host's Debian mirror) and cached in BUILD_DIR/vm-systemd/base.tar; each run unpacks it,
# installs the project into it (install_project below: `cmake --install` into the image, or later
# the .deb), configures it as docs/robot-pc.md tells an integrator, packs it into an ext4 disk and
# boots the host's Debian kernel on it with a busybox initramfs that loads virtio/ext4 and hands
# over to /lib/systemd/systemd.
#
# --clock icount (default): the guest's clocks count executed instructions (qemu -icount shift=0,
# sleep=off: 1 ns of guest time per emulated instruction; an idle guest jumps to its next timer),
# so what the guest sees does not depend on how loaded the host is: a host that gives the VM less
# CPU makes the run take longer in wall time, never makes comand or coman-sim miss a deadline the
# guest would have met. Single-threaded TCG (icount excludes multi-threaded TCG), so one host core.
# --clock host: the guest's clocks follow the host's (multi-threaded TCG, or KVM where /dev/kvm is
# usable): faster on an idle host, but under TCG on a loaded one the emulated pair misses its CAN
# deadlines (measured: 7-12 cycles/s, nodes lost, the robot fell; docs/robot-pc.md "Measured").
#
# Exit status: 0 every check passed, 1 a check failed or the VM misbehaved, 77 skipped (qemu, the
# kernel, mmdebstrap or the network to the Debian mirror missing; the reason is printed).
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
build=""
work=""
install_mode=cmake
timeout_s=1200
smp=""
clock=icount
while (($#)); do
  case "$1" in
    --build) build=$(cd "$2" && pwd); shift 2 ;;
    --work) work=$2; shift 2 ;;
    --install) install_mode=$2; shift 2 ;;
    --timeout) timeout_s=$2; shift 2 ;;
    --smp) smp=$2; shift 2 ;;
    --clock) clock=$2; shift 2 ;;
    *) echo "usage: $0 --build BUILD_DIR [--work DIR] [--install cmake|deb:FILE] [--timeout S] [--smp N] [--clock icount|host]" >&2; exit 2 ;;
  esac
done
[[ -n $build ]] || { echo "$0: --build BUILD_DIR is required" >&2; exit 2; }
[[ $clock == icount || $clock == host ]] || { echo "$0: --clock: expected icount or host, got '$clock'" >&2; exit 2; }
[[ -n $work ]] || work=$build/vm-systemd
# Absolute: the module copy below runs from /lib/modules (a relative --work put the CAN modules
# outside the image, and networkd could not create the vcans).
work=$(realpath -m "$work")
skip() { echo "SKIP: $*"; exit 77; }
fail() { echo "FAIL: $*" >&2; exit 1; }

[[ $(id -u) -eq 0 ]] || skip "needs root (unpacks a root file system with its owners and device nodes)"
qemu=$(command -v qemu-system-x86_64 || true)
[[ -n $qemu ]] || skip "qemu-system-x86_64 not installed (scripts/install-deps.sh installs qemu-system-x86)"
busybox=$(command -v busybox || true)
[[ -n $busybox ]] || skip "busybox not installed (busybox-static)"
{ ldd "$busybox" 2>&1 || true; } | grep -q "not a dynamic" || skip "$busybox is not statically linked (install busybox-static)"
for tool in cpio mke2fs debugfs depmod modprobe; do
  command -v $tool >/dev/null || skip "$tool not installed (cpio, e2fsprogs, kmod)"
done
for b in comand coman-sim comanctl; do
  [[ -x $build/bin/$b ]] || fail "$build/bin/$b not built"
done

# Newest installed Debian kernel with the vcan module.
kernel=""
kver=""
for k in $(ls -1 /boot/vmlinuz-* 2>/dev/null | sort -V -r); do
  v=${k#/boot/vmlinuz-}
  if [[ -r $k ]] && find "/lib/modules/$v/kernel/drivers/net/can" -name 'vcan.ko*' 2>/dev/null | grep -q .; then
    kernel=$k
    kver=$v
    break
  fi
done
[[ -n $kernel ]] || skip "no readable /boot/vmlinuz-* with can/vcan modules (install linux-image-amd64)"

t_start=$(date +%s)
mkdir -p "$work"
# Host CPU (user + system s) of this script's finished children so far: the cost of each phase.
# (`times` itself in this shell: in a pipe or $(...) it would report a subshell's.)
# cpu_s VAR: sets VAR.
cpu_s() {
  times >"$work/.times"
  printf -v "$1" '%s' "$(awk 'END { for (i = 1; i <= 2; i++) { split($i, a, /[ms]/); t += a[1] * 60 + a[2] } printf "%.0f", t }' "$work/.times")"
}
mkdir -p "$work"
set +e
"$here/build-image.sh" --out "$work" -- "$build/bin/comand" "$build/bin/coman-sim" "$build/bin/comanctl"
rc=$?
set -e
((rc == 77)) && exit 77
((rc == 0)) || fail "the base image could not be built (build-image.sh exit $rc)"
t_image=$(date +%s)
cpu_s cpu_image

stage=$work/stage
rm -rf "$stage"
mkdir -p "$stage"
tar -C "$stage" --numeric-owner -xf "$work/base.tar"

# The project's install into the image. One function, so that the .deb of the packaging work can
# replace `cmake --install` (--install deb:FILE) without touching the rest.
install_project() {
  case "$install_mode" in
    cmake)
      DESTDIR=$stage cmake --install "$build" >"$work/install.log"
      ;;
    deb:*)
      local deb=${install_mode#deb:}
      [[ -r $deb ]] || fail "--install $install_mode: no such file"
      cp "$deb" "$stage/tmp/comand.deb"
      chroot "$stage" dpkg -i /tmp/comand.deb >"$work/install.log" 2>&1 || fail "dpkg -i $deb in the image failed ($work/install.log)"
      rm -f "$stage/tmp/comand.deb"
      ;;
    *) fail "--install: expected cmake or deb:FILE, got '$install_mode'" ;;
  esac
}
install_project

# Where the install put things (prefix of the build: /usr/local by default, /usr for packages).
unit=$(cd "$stage" && ls -1 usr/lib/systemd/system/comand.service usr/local/lib/systemd/system/comand.service 2>/dev/null | head -n1 || true)
[[ -n $unit ]] || fail "the install put no comand.service into the image ($work/install.log)"
bindir=$(sed -n 's|^ExecStart=\(.*\)/comand --config .*|\1|p' "$stage/$unit")
etc=$(sed -n 's|^ExecStart=.* --config \(.*\)/comand.yaml$|\1|p' "$stage/$unit")
share=$(dirname "$bindir")/share/comand/config
[[ -x $stage$bindir/comand && -d $stage$share && -f $stage$etc/comand.yaml ]] ||
  fail "install layout: expected $bindir/comand, $share and $etc/comand.yaml in the image"

# The kernel's CAN modules for the image (loaded at boot by systemd-modules-load, as
# docs/robot-pc.md says), with their dependency data.
moddst=$stage/lib/modules/$kver
mkdir -p "$moddst/kernel"
(cd "/lib/modules/$kver" && find kernel/net/can kernel/drivers/net/can -name '*.ko*' -print0 |
  cpio -0 -pdm --quiet "$moddst")
cp "/lib/modules/$kver"/modules.{order,builtin,builtin.modinfo} "$moddst/" 2>/dev/null || true
depmod -b "$stage" "$kver"

# The integrator's steps of docs/robot-pc.md, done on the image instead of a robot PC.
configure_image() {
  local s=$stage
  echo robot-pc >"$s/etc/hostname"
  printf 'vcan\ncan_raw\n' >"$s/etc/modules-load.d/comand-vcan.conf"
  systemctl --root="$s" enable systemd-networkd.service coman-sim.service comand.service >/dev/null 2>&1
  # Minimal image: no getty competing for the console, no network waiting.
  systemctl --root="$s" mask serial-getty@ttyS0.service getty@tty1.service systemd-networkd-wait-online.service >/dev/null 2>&1
  # CPU accounting for the cost line of guest-test.sh (cpu.stat of each unit's cgroup), and
  # DefaultDeviceTimeoutSec: coman-sim.service waits for the sixteen vcan devices, which networkd
  # creates; on a loaded host the emulated boot took ~85 s to get there, close to the default 90 s
  # after which the unit would fail its Requires= (systemd 252 reads this from system.conf only;
  # the kernel command line's systemd.default_device_timeout_sec of earlier runs was ignored).
  mkdir -p "$s/etc/systemd/system.conf.d"
  printf '# robot-PC test VM only (scripts/vm/run-systemd-test.sh)\n[Manager]\nDefaultCPUAccounting=yes\nDefaultDeviceTimeoutSec=600s\n' \
    >"$s/etc/systemd/system.conf.d/50-vmtest.conf"

  # HIL configuration: comand on vcan0..4 against coman-sim. The shipped files use the default
  # classic plan (hal/coman_classic.yaml, vcan0..15); this test checks the robot PC's units, not the
  # plan, and keeps the CAN FD option (hal/coman_sim.yaml, vcan0..4: ~3x fewer frames per cycle)
  # in both, as tests/daemon/test_hil_vcan.cpp's drills do. Further deviations from the shipped files,
  # all because a TCG VM cannot hold 1 kHz (as in tests/daemon/test_hil_vcan.cpp, which says why
  # for each): relaxed CAN deadlines in a copy of the bus plan, deadline/stall rules of the
  # supervisor, read timeout, normal scheduling (realtime.priority 0). The CAN deadlines are
  # longer than the HIL test's (RPDO 10 s, heartbeats 30 s): on a host loaded by other builds the VM
  # ran comand at ~10 cycles/s with stalls of several seconds; the upper-body drives (an RPDO every
  # 4th cycle) timed out at 2 s and drive heartbeats were missed for over 10 s. The RPDO deadline
  # stays well below the watchdog's 20 s, so that the drives fault on their own while a stalled
  # daemon waits to be killed (drives_safe_while_down). These values date from --clock host; with
  # the instruction-counting clock the guest no longer stalls for the host's load, but its CPU
  # still runs the pair at ~460 cycles per guest second (every cycle overruns), so the relaxed
  # supervisor rules stay, and the CAN deadlines were kept as they were measured to pass.
  local plan=$s$etc/bus_plan.yaml
  sed -e 's/^heartbeat_producer_ms: .*/heartbeat_producer_ms: 500/' \
      -e 's/^heartbeat_timeout_ms: .*/heartbeat_timeout_ms: 30000/' \
      -e 's/^master_heartbeat_timeout_ms: .*/master_heartbeat_timeout_ms: 30000/' \
      -e 's/^rpdo_timeout_ms: .*/rpdo_timeout_ms: 10000/' \
      -e 's/^sdo_timeout_ms: .*/sdo_timeout_ms: 5000/' \
      -e 's/^boot_timeout_ms: .*/boot_timeout_ms: 30000/' \
      -e 's/^tpdo_miss_limit: .*/tpdo_miss_limit: 100/' "$s$share/hal/coman_sim.yaml" >"$plan"
  local kv
  for kv in heartbeat_producer_ms:500 heartbeat_timeout_ms:30000 master_heartbeat_timeout_ms:30000 \
            rpdo_timeout_ms:10000 sdo_timeout_ms:5000 boot_timeout_ms:30000 tpdo_miss_limit:100; do
    grep -q "^${kv%%:*}: ${kv#*:}\b" "$plan" || fail "$share/hal/coman_sim.yaml: no top-level ${kv%%:*} to relax for the VM"
  done
  local fd_interfaces='interfaces: {legs_a: vcan0, legs_b: vcan1, legs_c: vcan2, legs_d: vcan3, upper: vcan4}'
  grep -q '^interfaces: ' "$s$etc/coman_sim.yaml" || fail "$etc/coman_sim.yaml: no one-line interfaces map to replace"
  sed -i -e "s|^bus_plan: .*|bus_plan: $etc/bus_plan.yaml|" -e "s|^interfaces: .*|$fd_interfaces|" "$s$etc/coman_sim.yaml"
  # hil_vcan.yaml arms with a 0.5 s ramp: the gantry lets go after as long.
  grep -q '^hold_until_enabled: true' "$s$etc/coman_sim.yaml" || fail "$etc/coman_sim.yaml: expected hold_until_enabled: true"
  sed -i -e 's/^hold_release_delay_s: .*/hold_release_delay_s: 0.5/' "$s$etc/coman_sim.yaml"
  grep -q 'arm_ramp_s: 0.5' "$s$share/comand/hil_vcan.yaml" || fail "$share/comand/hil_vcan.yaml: expected arm_ramp_s: 0.5"
  sed -e "s|: \.\./|: $share/|" \
      -e "s|^bus_plan: .*|bus_plan: $etc/bus_plan.yaml|" \
      -e "s|^interfaces: .*|$fd_interfaces|" \
      -e "s|^controller_params: .*|controller_params: $etc/gains.yaml|" \
      -e 's|^read_timeout_us: .*|read_timeout_us: 100000|' \
      -e 's|^realtime: .*|realtime: {priority: 0, cpu: -1, lock_memory: true}|' \
      -e 's|deadline_miss_streak: 50|deadline_miss_streak: 100000|' \
      -e 's|deadline_window_cycles: 1000, deadline_window_misses: 100|deadline_window_cycles: 100000, deadline_window_misses: 100000|' \
      -e 's|stall_timeout_s: 0.25|stall_timeout_s: 10|' \
      -e 's|shutdown_stand_timeout_s: 5.0|shutdown_stand_timeout_s: 60|' \
      -e 's|auto_arm: true|auto_arm: false|' \
      -e 's|^control_socket: .*|control_socket: {path: /run/comand/comand.sock, mode: 0660, group: comand}|' \
      -e "s|^gains_files: .*|gains_files: {directories: [$etc], max_bytes: 262144}|" \
      "$s$share/comand/hil_vcan.yaml" >"$s$etc/comand.yaml"
  local want
  for want in '^interfaces: {legs_a: vcan0' 'read_timeout_us: 100000' 'priority: 0' 'deadline_miss_streak: 100000' 'deadline_window_misses: 100000' \
              'stall_timeout_s: 10' 'shutdown_stand_timeout_s: 60' 'auto_arm: false' 'group: comand' "directories: \[$etc\]"; do
    grep -q "$want" "$s$etc/comand.yaml" || fail "$share/comand/hil_vcan.yaml changed: the VM's copy lacks '$want'"
  done

  # The unit's start, stop and watchdog bounds are wall time for 1 kHz hardware; under TCG loading
  # the model, booting the drives and standing up from a walk take 5-20x longer, and on a loaded
  # host the VM's CPUs stall for over a second (a 1 s watchdog killed a healthy daemon there).
  # Everything else as shipped.
  mkdir -p "$s/etc/systemd/system/comand.service.d"
  printf '# TCG test VM only (scripts/vm/run-systemd-test.sh)\n[Service]\nTimeoutStartSec=300s\nTimeoutStopSec=120s\nWatchdogSec=20s\n' \
    >"$s/etc/systemd/system/comand.service.d/50-tcg-vm.conf"

  # The test harness: a oneshot unit after boot that runs the checks and powers the VM off.
  mkdir -p "$s/usr/local/libexec/comand-vmtest"
  # COMAND_VMTEST_GUEST: another guest script, for investigating by hand (the ctest uses the default).
  install -m 0755 "${COMAND_VMTEST_GUEST:-$repo/tests/daemon/systemd_vm/guest-test.sh}" "$s/usr/local/libexec/comand-vmtest/guest-test.sh"
  install -m 0644 "$repo/tests/daemon/systemd_vm/comand-vmtest.service" "$s/etc/systemd/system/comand-vmtest.service"
  sed -i "s|@ETC@|$etc|g; s|@BINDIR@|$bindir|g" "$s/usr/local/libexec/comand-vmtest/guest-test.sh"
  systemctl --root="$s" enable comand-vmtest.service >/dev/null 2>&1
}
configure_image

# ext4 disk from the staged tree (no loop mount needed).
disk=$work/disk.img
rm -f "$disk"
size_mb=$(($(du -sm "$stage" | cut -f1) + 400))
mke2fs -q -t ext4 -L robot-pc -d "$stage" "$disk" "${size_mb}M"

# Initramfs: busybox, virtio-pci/virtio-blk/ext4 with their dependencies, mount, switch_root.
ird=$work/initramfs
rm -rf "$ird"
mkdir -p "$ird"/{bin,proc,sys,dev,newroot,lib/modules}
cp "$busybox" "$ird/bin/busybox"
for a in sh mount insmod sleep switch_root echo; do ln -sf busybox "$ird/bin/$a"; done
mods=()
while read -r _ path; do
  dst=$ird/lib/modules/$(basename "${path%%.ko*}").ko
  [[ -e $dst ]] && continue
  case "$path" in
    *.ko) cp "$path" "$dst" ;;
    *.ko.xz) xz -dc "$path" >"$dst" ;;
    *.ko.zst) zstd -dc "$path" >"$dst" ;;
    *.ko.gz) gzip -dc "$path" >"$dst" ;;
  esac
  mods+=("/lib/modules/$(basename "$dst")")
done < <(for m in virtio_pci virtio_blk ext4 crc32c_generic; do modprobe -S "$kver" --show-depends "$m"; done | grep '^insmod ')
{
  echo '#!/bin/sh'
  echo 'mount -t devtmpfs dev /dev'
  for m in "${mods[@]}"; do echo "insmod $m 2>/dev/null"; done
  echo 'i=0; while [ ! -b /dev/vda ] && [ $i -lt 300 ]; do sleep 0.1; i=$((i+1)); done'
  echo 'mount -t ext4 -o rw /dev/vda /newroot || { echo "comand-vm: cannot mount /dev/vda"; exec sh; }'
  echo 'mount -o move /dev /newroot/dev'
  echo 'exec switch_root /newroot /lib/systemd/systemd'
} >"$ird/init"
chmod +x "$ird/init"
(cd "$ird" && find . | cpio -o -H newc --quiet | gzip -1) >"$work/initramfs.cpio.gz"
t_staged=$(date +%s)
cpu_s cpu_staged
echo "run-systemd-test.sh: image $(du -sh --apparent-size "$disk" | cut -f1) (used $(du -sh "$stage" | cut -f1)), kernel $kver; image ready after $((t_staged - t_start)) s (base $((t_image - t_start)) s; host CPU $cpu_image s for the base, $((cpu_staged - cpu_image)) s for staging)"

console=$work/console.log
results=$work/results.log
rm -f "$console" "$results"
# The guest's clock (see --clock above). With a usable /dev/kvm the guest runs at the host's
# speed and keeps the host's clock either way. icount: one vCPU by default (single-threaded TCG
# runs every vCPU on one host thread in turn anyway); host: two, multi-threaded TCG.
if [[ -w /dev/kvm ]]; then
  accel_opts=(-accel kvm)
  smp=${smp:-2}
elif [[ $clock == icount ]]; then
  accel_opts=(-accel tcg -icount shift=0,sleep=off)
  smp=${smp:-1}
else
  accel_opts=(-accel tcg,thread=multi)
  smp=${smp:-2}
fi
echo "run-systemd-test.sh: qemu ${accel_opts[*]} -smp $smp"
# mitigations=off: no speculative-execution mitigations in the emulated kernel (a throwaway test
# VM; every emulated instruction costs host CPU).
# Wall-time stamps of the checks' lines as they leave the VM (seconds since qemu started), for the
# cost table in docs/robot-pc.md: boot = the "VMTEST START" line, then each check.
: >"$results"
: >"$console"
stamp() {  # stamp FILE: its lines with the wall seconds since qemu started, as they arrive
  local n=0 line
  while :; do
    while IFS= read -r line; do  # complete lines only: a partial last one is read again next time
      n=$((n + 1))
      printf '%4d s  %s\n' "$(($(printf '%(%s)T' -1) - t_staged))" "${line%$'\r'}"
    done < <(tail -n +$((n + 1)) "$1")
    sleep 1
  done
}
stamp "$results" >"$work/results.times" &
stamper=$!
stamp "$console" >"$work/console.times" &
stamper2=$!
set +e
timeout "$timeout_s" "$qemu" -machine q35 "${accel_opts[@]}" -cpu max -smp "$smp" -m 1536 -display none -no-reboot \
  -monitor none -nic none \
  -serial "file:$console" -serial "file:$results" \
  -drive "file=$disk,if=virtio,format=raw,cache=unsafe" \
  -kernel "$kernel" -initrd "$work/initramfs.cpio.gz" \
  -append "console=ttyS0 root=/dev/vda rw panic=-1 loglevel=4 systemd.show_status=1 mitigations=off" </dev/null
qrc=$?
set -e
t_end=$(date +%s)
sleep 2  # the stamper reads once a second: its last lines
kill "$stamper" "$stamper2" 2>/dev/null || true
wait "$stamper" "$stamper2" 2>/dev/null || true
cpu_s cpu_end
cpu_vm=$((cpu_end - cpu_staged))
tr -d '\r' <"$results" >"$results.txt" 2>/dev/null || true
# The guest's whole journal (written at the end of guest-test.sh), read from the disk image.
rm -f "$work/journal.txt"
debugfs -R "dump /var/log/vmtest-journal.txt $work/journal.txt" "$disk" >/dev/null 2>&1 || true
[[ -s $work/journal.txt ]] && echo "run-systemd-test.sh: the guest's journal: $work/journal.txt"

cat "$results.txt"
if [[ -s $work/results.times ]]; then
  echo "run-systemd-test.sh: wall time of each step (s after qemu started; $work/results.times):"
  grep -E ' (VMTEST|CHECK [a-z_]+ (PASS|FAIL)|COST)' "$work/results.times" | cut -c1-110
  grep -m1 -E 'COST' "$work/results.times" || true
fi
# The boot's milestones on the console: systemd's first line, the daemon's READY=1.
if [[ -s $work/console.times ]]; then
  grep -m2 -E 'Welcome to|Started .*comand\.service' "$work/console.times" | sed 's/\x1b\[[0-9;]*m//g' | cut -c1-110 || true
fi
echo "run-systemd-test.sh: VM ran $((t_end - t_staged)) s wall, $cpu_vm s of host CPU; total $((t_end - t_start)) s wall, $((cpu_image + (cpu_staged - cpu_image) + cpu_vm)) s of host CPU (qemu exit $qrc; console $console)"
((qrc == 124)) && fail "the VM did not finish within ${timeout_s} s (console: $console)"
grep -q '^VMTEST DONE' "$results.txt" || { tail -n 40 "$console" >&2; fail "the VM stopped without a result (console: $console)"; }

# Every check the guest must have run (a missing one is a failure, not a pass).
expected=(boot vcan_networkd units_active unit_order ready_after_drives status_follows journald
          hardening group_allowed outsider_refused walk gains_set stop_command reload
          watchdog_restart drives_safe_while_down restarted_standing systemctl_stop_walking start_after_stop)
failed=0
for c in "${expected[@]}"; do
  if grep -q "^CHECK $c PASS" "$results.txt"; then continue; fi
  if grep -q "^CHECK $c FAIL" "$results.txt"; then echo "check $c failed" >&2; else echo "check $c did not run" >&2; fi
  failed=1
done
grep -q '^CHECK .* FAIL' "$results.txt" && failed=1
((failed == 0)) || fail "the robot-PC checks in the VM failed (results: $results.txt, console: $console)"
echo "PASS: all ${#expected[@]} robot-PC checks passed under systemd"
