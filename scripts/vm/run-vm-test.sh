#!/usr/bin/env bash
# Runs test binaries against real kernel SocketCAN (vcan) inside a small qemu VM, for machines
# whose own kernel has no CAN support. No KVM needed (TCG software emulation), nothing downloaded:
# the VM boots Debian's linux-image-amd64 kernel from /boot with a busybox initramfs holding the
# kernel's can/can-raw/can-dev/vcan modules, the test binaries and their shared libraries (ldd),
# and the repository's config/ (at the same absolute path the tests were compiled with).
#
#   run-vm-test.sh [--work DIR] [--vcan N] [--timeout S] [--smp N] [--skip-if-native] [--pack FILE]...
#                  [--export DIR] -- BINARY[:GTEST_FILTER] ...
#
# --smp N gives the VM N virtual CPUs (default 1); the HIL test uses 2 so that comand and
# coman-sim do not take turns on one emulated CPU.
# --pack FILE copies a program the tests start themselves (e.g. coman-sim) and its shared libraries
# into the VM at its host path, without running it.
# --vcan N creates vcan0..vcan(N-1) (default 16: the classic plan config/hal/coman_classic.yaml).
# --export DIR: the tests see COMAND_VM_EXPORT=/export; whatever they leave there is written as a
# tar stream to a virtio disk (virtio_blk and its modules are loaded for it) and unpacked into DIR
# on the host after the VM ends, e.g. a CAN capture for a host-side decoder (tshark).
#
# Exit status: 0 all tests passed, 1 a test failed or the VM misbehaved, 77 skipped (qemu, kernel
# or modules missing; the reason is printed).
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
work=""
vcan=16
timeout_s=600
smp=1
skip_if_native=0
packs=()
export_dir=""
while (($#)); do
  case "$1" in
    --skip-if-native) skip_if_native=1; shift ;;
    --work) work=$2; shift 2 ;;
    --vcan) vcan=$2; shift 2 ;;
    --timeout) timeout_s=$2; shift 2 ;;
    --smp) smp=$2; shift 2 ;;
    --pack) packs+=("$2"); shift 2 ;;
    --export) export_dir=$2; shift 2 ;;
    --) shift; break ;;
    *) break ;;
  esac
done
(($#)) || { echo "usage: $0 [--work DIR] [--vcan N] -- BINARY[:FILTER]..." >&2; exit 2; }

skip() { echo "SKIP: $*"; exit 77; }

if ((skip_if_native)) && [[ -e /sys/class/net/vcan0 ]]; then
  skip "this kernel has vcan0 natively: the vcan test cases run directly (not skipped) in test_hal_e2e/test_hal_socketcan"
fi
qemu=$(command -v qemu-system-x86_64 || true)
[[ -n $qemu ]] || skip "qemu-system-x86_64 not installed (scripts/install-deps.sh installs qemu-system-x86)"
busybox=$(command -v busybox || true)
[[ -n $busybox ]] || skip "busybox not installed (busybox-static)"
file -L "$busybox" 2>/dev/null | grep -q "statically linked" || ldd "$busybox" 2>&1 | grep -q "not a dynamic" ||
  skip "$busybox is not statically linked (install busybox-static)"
command -v cpio >/dev/null || skip "cpio not installed"

# Newest installed Debian kernel that ships the vcan module.
kernel=""
modroot=""
for k in $(ls -1 /boot/vmlinuz-* 2>/dev/null | sort -V -r); do
  ver=${k#/boot/vmlinuz-}
  if [[ -r $k ]] && find "/lib/modules/$ver/kernel/drivers/net/can" -name 'vcan.ko*' 2>/dev/null | grep -q .; then
    kernel=$k
    modroot=/lib/modules/$ver/kernel
    break
  fi
done
[[ -n $kernel ]] || skip "no readable /boot/vmlinuz-* with can/vcan modules (install linux-image-amd64)"

[[ -n $work ]] || work=$(mktemp -d "${TMPDIR:-/tmp}/comand-vm.XXXXXX")
root=$work/root
rm -rf "$root"
mkdir -p "$root"/{bin,sbin,proc,sys,dev,tmp,lib/modules,etc}
cp "$busybox" "$root/bin/busybox"
for applet in sh mount insmod ip poweroff cat echo sleep timeout mkdir ls uname tar sync; do
  ln -sf busybox "$root/bin/$applet"
done

# Modules in dependency order; decompress .ko.xz / .ko.zst (busybox insmod wants plain ELF).
mods=()
modlist=(net/can/can net/can/can-raw drivers/net/can/dev/can-dev drivers/net/can/vcan)
if [[ -n $export_dir ]]; then
  modlist+=(drivers/virtio/virtio_ring drivers/virtio/virtio drivers/virtio/virtio_pci_legacy_dev
            drivers/virtio/virtio_pci_modern_dev drivers/virtio/virtio_pci drivers/block/virtio_blk)
fi
for m in "${modlist[@]}"; do
  src=$(ls "$modroot/$m".ko* 2>/dev/null | head -n1 || true)
  [[ -n $src ]] || skip "module $m missing under $modroot"
  dst=$root/lib/modules/$(basename "$m").ko
  case "$src" in
    *.ko) cp "$src" "$dst" ;;
    *.ko.xz) xz -dc "$src" >"$dst" ;;
    *.ko.zst) zstd -dc "$src" >"$dst" ;;
    *.ko.gz) gzip -dc "$src" >"$dst" ;;
  esac
  mods+=("/lib/modules/$(basename "$m").ko")
done

# Test binaries and every shared library they need, at their host paths.
copy_with_libs() {
  local f=$1
  mkdir -p "$root$(dirname "$f")"
  cp -L "$f" "$root$f"
  ldd "$f" 2>/dev/null | awk '$2 == "=>" && $3 ~ /^\// {print $3} $1 ~ /^\// {print $1}' | while read -r lib; do
    [[ -e $root$lib ]] && continue
    mkdir -p "$root$(dirname "$lib")"
    cp -L "$lib" "$root$lib"
  done
}
for f in ${packs[@]+"${packs[@]}"}; do
  f=$(readlink -f "$f")
  [[ -x $f ]] || { echo "--pack: not an executable: $f" >&2; exit 1; }
  copy_with_libs "$f"
done
runs=()
for spec in "$@"; do
  bin=${spec%%:*}
  filter=""
  [[ $spec == *:* ]] && filter=${spec#*:}
  bin=$(readlink -f "$bin")
  [[ -x $bin ]] || { echo "not an executable: $bin" >&2; exit 1; }
  copy_with_libs "$bin"
  runs+=("$bin|$filter")
done
# The tests read config/ from the source tree they were built from.
mkdir -p "$root$repo"
cp -r "$repo/config" "$root$repo/config"

{
  echo '#!/bin/sh'
  echo 'mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev 2>/dev/null'
  echo 'echo "comand-vm: kernel $(uname -r)"'
  for m in "${mods[@]}"; do echo "insmod $m || echo 'comand-vm: insmod $m failed'"; done
  echo "i=0; while [ \$i -lt $vcan ]; do"
  echo '  ip link add dev vcan$i type vcan && ip link set vcan$i mtu 72 && ip link set vcan$i up || echo "comand-vm: vcan$i setup failed"'
  echo '  i=$((i+1)); done'
  echo 'ip link set lo up'
  echo 'status=0'
  if [[ -n $export_dir ]]; then echo 'mkdir -p /export; export COMAND_VM_EXPORT=/export'; fi
  for r in "${runs[@]}"; do
    bin=${r%%|*}
    filter=${r#*|}
    args=""
    [[ -n $filter ]] && args="--gtest_filter=$filter"
    echo "echo 'comand-vm: running $(basename "$bin") $args'"
    echo "cd $repo && $bin $args --gtest_color=no; rc=\$?"
    echo "echo \"COMAND_VM_RESULT $(basename "$bin") rc=\$rc\""
    echo '[ $rc -eq 0 ] || status=1'
  done
  [[ -z $export_dir ]] || echo 'if [ -b /dev/vda ]; then tar -cf /dev/vda -C /export . && sync && echo "comand-vm: exported $(ls /export)"; else echo "comand-vm: no /dev/vda for the export"; status=1; fi'
  echo 'echo "COMAND_VM_DONE status=$status"'
  echo 'poweroff -f'
} >"$root/init"
chmod +x "$root/init"

(cd "$root" && find . | cpio -o -H newc --quiet | gzip -1) >"$work/initramfs.cpio.gz"
echo "comand-vm: kernel $kernel, initramfs $(du -h "$work/initramfs.cpio.gz" | cut -f1), work dir $work"

log=$work/console.log
accel=tcg
[[ -w /dev/kvm ]] && accel=kvm:tcg
disk=()
if [[ -n $export_dir ]]; then
  rm -f "$work/export.img"
  truncate -s 1G "$work/export.img"  # sparse; the guest writes a tar stream from sector 0
  disk=(-drive "file=$work/export.img,format=raw,if=virtio")
fi
set +e
timeout "$timeout_s" "$qemu" -machine q35,accel=$accel -cpu max -smp "$smp" -m 1024 -nographic -no-reboot \
  -kernel "$kernel" -initrd "$work/initramfs.cpio.gz" ${disk[@]+"${disk[@]}"} \
  -append "console=ttyS0 panic=-1 quiet loglevel=3 mitigations=off rdinit=/init" </dev/null >"$log" 2>&1
qrc=$?
set -e
# Show the tests' output (not the kernel's boot messages).
sed -n '/comand-vm:/,$p' "$log" | tr -d '\r'
if ((qrc == 124)); then
  echo "FAIL: the VM did not finish within ${timeout_s} s" >&2
  exit 1
fi
if ! grep -q "COMAND_VM_DONE" "$log"; then
  echo "FAIL: the VM stopped without a result (qemu exit $qrc); console log: $log" >&2
  tail -n 30 "$log" >&2
  exit 1
fi
if grep -q "COMAND_VM_DONE status=0" "$log"; then
  if [[ -n $export_dir ]]; then
    rm -rf "$export_dir"
    mkdir -p "$export_dir"
    tar -xf "$work/export.img" -C "$export_dir" || { echo "FAIL: the export disk $work/export.img holds no tar stream" >&2; exit 1; }
    rm -f "$work/export.img"
    echo "comand-vm: exported into $export_dir: $(ls "$export_dir" | tr '\n' ' ')"
  fi
  echo "PASS: all VM tests passed"
  exit 0
fi
echo "FAIL: a test failed inside the VM (console log: $log)" >&2
exit 1
