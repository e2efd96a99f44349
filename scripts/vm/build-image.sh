#!/usr/bin/env bash
# Builds (once, then cached) the base root file system of the robot-PC test image: a small Debian 12
# (bookworm) with systemd as PID 1, made by mmdebstrap from the Debian mirror this machine's apt
# uses (/etc/apt/sources.list*). Holds systemd, udev, dbus, kmod, iproute2, can-utils, passwd, mawk and
# the Debian packages that provide the shared libraries of the given programs (ldd + dpkg -S), so
# the project's install (cmake --install or its .deb) runs in it. No kernel: the VM boots the host's
# Debian kernel (scripts/vm/run-systemd-test.sh).
#
#   build-image.sh --out DIR [--suite bookworm] [--mirror URL] [--] PROGRAM...
#
# Writes DIR/base.tar (the root file system) and DIR/base.key (what it was built from: package
# list, mirrors, suite, this script's version). A second call with the same key does nothing.
# Exit status: 0 built or cached, 1 failed, 77 cannot be built here (no mmdebstrap, no network to
# the mirror; the reason is printed).
set -euo pipefail

# Bump when the image recipe changes in a way the key below does not capture.
recipe_version=2
out=""
suite=bookworm
mirror_opt=
while (($#)); do
  case "$1" in
    --out) out=$2; shift 2 ;;
    --suite) suite=$2; shift 2 ;;
    --mirror) mirror_opt=$2; shift 2 ;;
    --) shift; break ;;
    *) break ;;
  esac
done
[[ -n $out ]] || { echo "usage: $0 --out DIR [--] PROGRAM..." >&2; exit 2; }
skip() { echo "SKIP: $*"; exit 77; }
command -v mmdebstrap >/dev/null || skip "mmdebstrap not installed (scripts/install-deps.sh installs it)"

# Mirrors: the first deb URI of the host's apt sources for Debian and for Debian security
# (deb822 .sources or one-line .list), else deb.debian.org.
mirror=""
security=""
for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources; do
  [[ -r $f ]] || continue
  while read -r uri; do
    case "$uri" in
      *debian-security*) [[ -n $security ]] || security=$uri ;;
      */debian|*/debian/) [[ -n $mirror ]] || mirror=${uri%/} ;;
    esac
  done < <(sed -n -e 's/^URIs:[[:space:]]*//p' -e 's/^deb[[:space:]]\+\(\[[^]]*\][[:space:]]\+\)\?\([^[:space:]]\+\).*/\2/p' "$f" |
           tr ' ' '\n' | grep -E '^https?://')
done
[[ -n $mirror_opt ]] && mirror=${mirror_opt%/}
[[ -n $mirror ]] || mirror=http://deb.debian.org/debian
[[ -n $security ]] || security=${mirror%/debian}/debian-security
sources=("deb $mirror $suite main" "deb $mirror $suite-updates main" "deb ${security%/} $suite-security main")

# The runtime libraries of the programs, as Debian packages (one dpkg -S for all: it is slow).
lib_packages() {
  local libs lib candidates=() found
  libs=$(for p in "$@"; do ldd "$p" 2>/dev/null | awk '$2 == "=>" && $3 ~ /^\// {print $3}'; done | sort -u)
  for lib in $libs; do candidates+=("$lib" "/usr$lib" "$(readlink -f "$lib")"); done
  found=$(dpkg -S "${candidates[@]}" 2>/dev/null || true)
  for lib in $libs; do
    sed 's/^.*: //' <<<"$found" | grep -q -F -x -e "$lib" -e "/usr$lib" -e "$(readlink -f "$lib")" ||
      { echo "build-image.sh: no Debian package provides $lib (needed by $*)" >&2; exit 1; }
  done
  sed -n 's/^\([^:,]*\)\(:[a-z0-9]*\)\{0,1\}: .*/\1/p' <<<"$found" | sort -u
}
libs=$(lib_packages "$@")
base_packages=(systemd systemd-sysv udev dbus kmod iproute2 can-utils passwd mawk)
packages=$(printf '%s\n' "${base_packages[@]}" $libs | sort -u | paste -sd, -)

key=$(printf 'recipe %s\nsuite %s\nsources %s\npackages %s\n' "$recipe_version" "$suite" "${sources[*]}" "$packages")
mkdir -p "$out"
# One build at a time per DIR: scripts/test.sh starts one while the rest of the project compiles,
# and the robot-PC test's own call then waits here for it and finds the image cached.
exec 8>"$out/build.lock"
if ! flock -n 8; then
  echo "build-image.sh: another build of $out/base.tar is running: waiting for it"
  flock 8
fi
if [[ -s $out/base.tar && -f $out/base.key ]] && [[ $(cat "$out/base.key") == "$key" ]]; then
  echo "build-image.sh: cached $out/base.tar ($(du -h "$out/base.tar" | cut -f1))"
  exit 0
fi

# Reachability of the mirror, so that "no network" is a skip and everything else a failure.
probe=$(mktemp)
if ! timeout 60 /usr/lib/apt/apt-helper download-file "$mirror/dists/$suite/Release" "$probe" >/dev/null 2>&1 8>&-; then
  rm -f "$probe"
  skip "the Debian mirror $mirror is not reachable (no network): cannot build the test image"
fi
rm -f "$probe"

# Debs this machine's apt already downloaded (scripts/install-deps.sh on a fresh machine leaves
# those it installed in /var/cache/apt/archives): hard-linked into the image's apt cache, where apt
# checks each against the mirror's index (size and hash) and downloads only what is missing or
# different. A cache on another file system is left alone (no copying). The links are removed
# from the image before it is packed.
seed_hook='mkdir -p "$1/var/cache/apt/archives" && { find /var/cache/apt/archives -maxdepth 1 -name "*.deb" -exec ln -f -t "$1/var/cache/apt/archives" {} + 2>/dev/null || true; }'
echo "build-image.sh: building $out/base.tar from $mirror ($suite): $packages"
t0=$(date +%s)
rm -f "$out/base.tar" "$out/base.key"
# Essential packages plus the list. What a robot PC's test image never reads is not unpacked
# (documentation, manual pages, translations: a third less to unpack, pack and copy), dpkg does not
# fsync each file (the image is rebuilt from scratch if anything goes wrong), and apt fetches no
# translated package descriptions.
mmdebstrap --variant=essential --format=tar --include="$packages" \
  --dpkgopt='path-exclude=/usr/share/doc/*' --dpkgopt='path-include=/usr/share/doc/*/copyright' \
  --dpkgopt='path-exclude=/usr/share/man/*' --dpkgopt='path-exclude=/usr/share/info/*' \
  --dpkgopt='path-exclude=/usr/share/locale/*' --dpkgopt='path-include=/usr/share/locale/locale.alias' \
  --dpkgopt='force-unsafe-io' --aptopt='Acquire::Languages "none"' \
  --setup-hook="$seed_hook" --customize-hook='find "$1/var/cache/apt/archives" -maxdepth 1 -name "*.deb" -delete' \
  "$suite" "$out/base.tar.part" "${sources[@]}" 8>&-
mv "$out/base.tar.part" "$out/base.tar"
printf '%s' "$key" >"$out/base.key"
echo "build-image.sh: built $out/base.tar ($(du -h "$out/base.tar" | cut -f1)) in $(($(date +%s) - t0)) s"
