#!/usr/bin/env bash
# The .deb: cpack -G DEB from the build tree, inspected with dpkg-deb (contents, control fields,
# conffiles, maintainer scripts), then installed, removed and purged in an empty root with
# dpkg --root --force-script-chrootless (the maintainer scripts honour DPKG_ROOT, so nothing on
# this machine is touched). Skips (77) without dpkg-deb, fakeroot-free root rights or cpack.
#   deb_test.sh BUILD_DIR
set -euo pipefail
build=$(realpath "$1")
work=$build/packaging-test/deb
fail() { echo "FAIL: $*" >&2; exit 1; }
for p in cpack dpkg-deb dpkg systemd-sysusers systemd-tmpfiles deb-systemd-helper; do
  command -v "$p" >/dev/null || { echo "skip: $p not installed"; exit 77; }
done
[[ $(id -u) -eq 0 ]] || { echo "skip: dpkg --root needs root (the files are installed root-owned)"; exit 77; }
rm -rf "$work"
mkdir -p "$work"

(cd "$build" && cpack -G DEB -B "$work/out" >"$work/cpack.log" 2>&1) || { cat "$work/cpack.log" >&2; fail "cpack -G DEB"; }
debs=("$work"/out/comand_*.deb)
[[ ${#debs[@]} -eq 1 && -f ${debs[0]} ]] || fail "expected one comand_*.deb in $work/out"
deb=${debs[0]}

# Control fields and contents.
[[ $(dpkg-deb -f "$deb" Package) == comand ]] || fail "Package field"
depends=$(dpkg-deb -f "$deb" Depends)
for d in systemd init-system-helpers libc6 libyaml-cpp; do
  grep -q "$d" <<<"$depends" || fail "Depends lacks $d: $depends"
done
dpkg-deb -c "$deb" | awk '{print $6}' | sed 's|^\./|/|' >"$work/contents"
for f in /usr/bin/comand /usr/bin/comanctl /usr/bin/coman-sim /usr/bin/coman-scenario /usr/bin/coman-campaign \
         /usr/lib/systemd/system/comand.service /usr/lib/systemd/system/coman-sim.service \
         /usr/lib/systemd/network/80-can.network /usr/lib/systemd/network/70-vcan0.netdev \
         /usr/lib/sysusers.d/comand.conf /usr/lib/tmpfiles.d/comand.conf \
         /etc/comand/comand.yaml /etc/comand/comand-robot.yaml /etc/comand/coman_sim.yaml /etc/comand/gains.yaml \
         /usr/share/comand/config/robots/coman/robot.yaml /usr/share/comand/config/comand/hil_vcan.yaml \
         /usr/share/man/man1/comanctl.1.gz /usr/share/man/man1/comand.1.gz \
         /usr/share/bash-completion/completions/comanctl \
         /usr/share/doc/comand/README.md /usr/share/doc/comand/copyright /usr/share/doc/comand/LICENSE \
         /usr/share/doc/comand/docs/deployment.md /usr/share/doc/comand/docs/viewer.md \
         /usr/bin/coman-view /usr/share/man/man1/coman-view.1.gz /usr/share/bash-completion/completions/coman-view \
         /usr/share/comand/web/index.html /usr/share/comand/web/app.js /usr/share/comand/web/foxglove.js \
         /usr/share/comand/web/style.css /usr/share/comand/web/node_modules/three/build/three.module.js \
         /usr/share/comand/web/node_modules/three/examples/jsm/loaders/STLLoader.js \
         /usr/share/comand/web/node_modules/three/examples/jsm/loaders/ColladaLoader.js \
         /usr/share/comand/web/node_modules/urdf-loader/src/URDFLoader.js \
         /usr/share/comand/web/node_modules/uplot/dist/uPlot.esm.js \
         /usr/include/comand/daemon/runtime.hpp; do
  grep -qx -- "$f" "$work/contents" || fail "$f is not in the package"
done
grep -q '^/usr/lib/.*cmake/comand/comandConfig.cmake$' "$work/contents" || fail "comandConfig.cmake is not in the package"
if grep -q '^/usr/local\|^/usr/etc' "$work/contents"; then fail "files under /usr/local or /usr/etc: $(grep '^/usr/local\|^/usr/etc' "$work/contents" | head -3)"; fi
mkdir -p "$work/x"
dpkg-deb --fsys-tarfile "$deb" | tar -x -C "$work/x" ./usr/lib/systemd/system/comand.service ./etc/comand/comand.yaml
grep -qx 'ExecStart=/usr/bin/comand --config /etc/comand/comand.yaml' "$work/x/usr/lib/systemd/system/comand.service" \
  || fail "packaged comand.service: $(grep ExecStart "$work/x/usr/lib/systemd/system/comand.service")"
grep -q '^bus_plan: /usr/share/comand/config/hal/coman_classic.yaml' "$work/x/etc/comand/comand.yaml" || fail "packaged comand.yaml paths"
# The licence: BSD-3-Clause in LICENSE, and a machine-readable Debian copyright file
# (copyright-format 1.0) naming it and the licences of the page's npm packages.
dpkg-deb --fsys-tarfile "$deb" | tar -x -C "$work/x" ./usr/share/doc/comand/copyright ./usr/share/doc/comand/LICENSE \
  ./usr/share/comand/web/index.html
grep -q '^BSD 3-Clause License$' "$work/x/usr/share/doc/comand/LICENSE" || fail "LICENSE is not the BSD 3-Clause licence"
grep -q '^Copyright (c) 2026, the comand authors$' "$work/x/usr/share/doc/comand/LICENSE" || fail "LICENSE copyright line"
python3 - "$work/x/usr/share/doc/comand/copyright" <<'PY' || fail "copyright file"
import sys, os
paras = [p for p in open(sys.argv[1]).read().split("\n\n") if p.strip()]
def fields(p):
    out, key = {}, None
    for line in p.strip("\n").split("\n"):
        if line.startswith((" ", "\t")):
            assert key, f"continuation line without a field: {line!r}"
            out[key] += "\n" + line
        else:
            key, _, value = line.partition(":")
            assert _, f"not a field: {line!r}"
            out[key] = value.strip()
    return out
ps = [fields(p) for p in paras]
assert ps[0].get("Format") == "https://www.debian.org/doc/packaging-manuals/copyright-format/1.0/", "Format field"
files = [p for p in ps[1:] if "Files" in p]
assert files and files[0]["Files"] == "*" and files[0]["License"] == "BSD-3-Clause", f"Files: * stanza {files[:1]}"
assert "the comand authors" in files[0]["Copyright"], "copyright holder"
standalone = {p["License"].split("\n")[0] for p in ps[1:] if "Files" not in p}
for f in files:
    assert "Copyright" in f and "License" in f, f"Files stanza {f['Files']} lacks Copyright or License"
    name = f["License"].split("\n")[0]
    assert name in standalone or "\n" in f["License"] or os.path.exists("/usr/share/common-licenses/" + name), \
        f"licence {name} of {f['Files']} has no text"
for pkg in ("three", "uplot", "urdf-loader"):
    assert any(pkg in f["Files"] for f in files), f"no stanza for the page's {pkg}"
print("copyright: ok,", len(files), "Files stanzas")
PY

# Control archive: conffiles and maintainer scripts.
dpkg-deb -e "$deb" "$work/control"
diff <(sort "$work/control/conffiles") <(printf '%s\n' /etc/comand/coman_sim.yaml /etc/comand/comand-robot.yaml /etc/comand/comand.yaml /etc/comand/gains.yaml) \
  || fail "conffiles differ"
for s in postinst prerm postrm; do
  [[ -x $work/control/$s ]] || fail "maintainer script $s missing or not executable"
  sh -n "$work/control/$s" || fail "$s: shell syntax"
done
grep -q 'systemd-sysusers' "$work/control/postinst" || fail "postinst does not create the user"
grep -q 'deb-systemd-helper enable' "$work/control/postinst" || fail "postinst does not enable the units"

# Install, remove, purge in an empty root.
root=$work/root
mkdir -p "$root/var/lib/dpkg/info" "$root/var/lib/dpkg/updates" "$root/etc"
: >"$root/var/lib/dpkg/status"
: >"$root/var/lib/dpkg/available"
dpkgr() { dpkg --root="$root" --force-script-chrootless --force-depends --log=/dev/null "$@"; }
dpkgr -i "$deb" >"$work/dpkg-install.log" 2>&1 || { cat "$work/dpkg-install.log" >&2; fail "dpkg -i"; }
[[ $(dpkg-query --root="$root" -W -f='${db:Status-Abbrev}' comand) == "ii " ]] || fail "not installed: $(dpkg-query --root="$root" -W -f='${db:Status-Abbrev}' comand)"
[[ -x $root/usr/bin/comand ]] || fail "/usr/bin/comand not unpacked"
grep -q '^comand:x:' "$root/etc/passwd" || fail "user comand not created"
gid=$(awk -F: '$1 == "comand" {print $3}' "$root/etc/group")
[[ -n $gid ]] || fail "group comand not created"
[[ $(stat -c '%a %g' "$root/etc/comand") == "775 $gid" ]] || fail "/etc/comand: $(stat -c '%a %U:%g' "$root/etc/comand"), expected 775 root:comand"
[[ $(readlink "$root/etc/systemd/system/multi-user.target.wants/comand.service") == /usr/lib/systemd/system/comand.service ]] \
  || fail "comand.service not enabled (multi-user.target.wants)"
[[ -L $root/etc/systemd/system/multi-user.target.wants/coman-sim.service ]] || fail "coman-sim.service not enabled"

dpkgr --remove comand >"$work/dpkg-remove.log" 2>&1 || { cat "$work/dpkg-remove.log" >&2; fail "dpkg --remove"; }
[[ $(dpkg-query --root="$root" -W -f='${db:Status-Abbrev}' comand) == "rc " ]] || fail "after remove: not in config-files state"
[[ ! -e $root/usr/bin/comand && ! -e $root/usr/share/comand ]] || fail "programs or data left after remove"
for f in comand.yaml comand-robot.yaml coman_sim.yaml gains.yaml; do
  [[ -f $root/etc/comand/$f ]] || fail "conffile /etc/comand/$f removed by remove (only purge may)"
done
left=$(cd "$root" && find . -path './usr/*' \( -type f -o -type l \) | head -5)
[[ -z $left ]] || fail "files left in /usr after remove: $left"

dpkgr --purge comand >"$work/dpkg-purge.log" 2>&1 || { cat "$work/dpkg-purge.log" >&2; fail "dpkg --purge"; }
[[ -z $(dpkg-query --root="$root" -W -f='${db:Status-Abbrev}' comand 2>/dev/null) ]] || fail "still known to dpkg after purge"
[[ ! -e $root/etc/comand ]] || fail "/etc/comand left after purge: $(ls -A "$root/etc/comand")"
# What may stay: dpkg's database, the user and group (Debian policy), empty directories.
left=$(cd "$root" && find . \( -type f -o -type l \) ! -path './var/lib/dpkg/*' \
       ! -regex '\./etc/\(passwd\|group\|shadow\|gshadow\|\.pwd\.lock\)-?' | sort)
[[ -z $left ]] || fail "left after purge: $left"
echo "deb test: ok ($(basename "$deb"), $(stat -c %s "$deb") bytes, $(wc -l <"$work/contents") entries)"
rm -rf "$work"
