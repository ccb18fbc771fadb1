#!/usr/bin/env bash
# tools/vcan_qemu/run.sh: run pytest against a real SocketCAN vcan0, even on a host kernel
# without CAN, by booting a tiny Debian guest under qemu (TCG, no network device).
#
#   tools/vcan_qemu/run.sh [OPTIONS] [--] [PYTEST ARGS / TEST PATHS ...]
#
# See docs/vcan_qemu.md.  Exit status: 0 only if the tests passed (in qemu: qemu exited 1 via
# isa-debug-exit AND the console shows this run's pass line); non-zero otherwise.
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
PROJECT=$(cd "$HERE/../.." && pwd)
CACHE_ROOT=${VCAN_QEMU_CACHE:-$PROJECT/tools/.cache/vcan_qemu}
TIMEOUT=${VCAN_QEMU_TIMEOUT:-240}
HOST_PYTHON=${VCAN_QEMU_HOST_PYTHON:-python3}
MODE=auto            # auto | qemu | direct
BUILD_ONLY=0
SHELL_MODE=0
KERNEL_ARGS=${VCAN_QEMU_KERNEL_ARGS:-quiet}
REBUILD=0
EXTRA_ENV=()
# Kernel modules the guest needs (kmod resolves their dependencies: can, can-dev, virtio,
# virtio_ring, 9pnet, netfs, fscache, ...).  can-gw/can-isotp are shipped, not loaded.
GUEST_MODULES=(vcan can-raw can-bcm can-gw can-isotp virtio_pci 9pnet_virtio 9p)
GUEST_ENV=(PYTHONPATH=/src PYTHONDONTWRITEBYTECODE=1 PANTO_CAN_INTERFACE=socketcan
           PANTO_CAN_CHANNEL=vcan0 PANTO_IN_VCAN_GUEST=1)
DEFAULT_TESTS=(test/vcan_guest_smoke_test.py)

log() { printf 'vcan_qemu: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 2; }

usage() {
    cat <<EOF
usage: tools/vcan_qemu/run.sh [OPTIONS] [--] [PYTEST ARGS ...]

Runs  python3 -m pytest -p no:cacheprovider -q ARGS  with PANTO_CAN_INTERFACE=socketcan
PANTO_CAN_CHANNEL=vcan0, on the host if its kernel has vcan, else in a qemu guest.
Default ARGS: ${DEFAULT_TESTS[*]}

options (before the pytest arguments):
  --qemu           always use the qemu guest
  --direct         always run on the host (needs vcan0 or a loadable vcan module)
  --timeout SEC    kill qemu after SEC seconds (default $TIMEOUT, env VCAN_QEMU_TIMEOUT)
  --env NAME=VAL   extra environment variable for the test run (repeatable)
  --build-only     build (or check) the cached guest and exit
  --shell          boot the guest with an interactive shell instead of pytest (debugging)
  --rebuild        rebuild the guest even if a cached one matches
  --cache DIR      cache folder (default tools/.cache/vcan_qemu, env VCAN_QEMU_CACHE)
  -h, --help       this text
env: VCAN_QEMU_KERNEL_ARGS (default "quiet"; "" shows the kernel log),
     VCAN_QEMU_HOST_PYTHON (python whose pip fills the guest; default python3)
EOF
}

while [[ $# -gt 0 ]]; do
    case $1 in
        --qemu) MODE=qemu; shift ;;
        --direct) MODE=direct; shift ;;
        --timeout) TIMEOUT=${2:?--timeout needs a value}; shift 2 ;;
        --env) [[ ${2:-} == *=* ]] || die "--env needs NAME=VALUE"; EXTRA_ENV+=("$2"); shift 2 ;;
        --build-only) BUILD_ONLY=1; MODE=qemu; shift ;;
        --shell) SHELL_MODE=1; MODE=qemu; shift ;;
        --rebuild) REBUILD=1; shift ;;
        --cache) CACHE_ROOT=${2:?--cache needs a folder}; shift 2 ;;
        -h|--help) usage; exit 0 ;;
        --) shift; break ;;
        *) break ;;
    esac
done
PYTEST_ARGS=("$@")
[[ ${#PYTEST_ARGS[@]} -gt 0 ]] || PYTEST_ARGS=("${DEFAULT_TESTS[@]}")
[[ $TIMEOUT =~ ^[0-9]+$ ]] || die "--timeout must be a whole number of seconds"

# ----------------------------------------------------------------------------------------------
# direct mode: the host kernel has SocketCAN
# ----------------------------------------------------------------------------------------------
host_vcan_ready() {
    if ip link show vcan0 >/dev/null 2>&1; then
        modprobe -q can_raw 2>/dev/null || true
        ip link set vcan0 up 2>/dev/null || true
        return 0
    fi
    modprobe -q vcan 2>/dev/null && modprobe -q can_raw 2>/dev/null || return 1
    modprobe -q can_bcm 2>/dev/null || true
    ip link add dev vcan0 type vcan 2>/dev/null || return 1
    ip link set vcan0 up 2>/dev/null || return 1
    log "created vcan0 on the host"
}

run_direct() {
    log "running on the host (its kernel has vcan)"
    local env=(PYTHONPATH="$PROJECT${PYTHONPATH:+:$PYTHONPATH}" PYTHONDONTWRITEBYTECODE=1
               PANTO_CAN_INTERFACE=socketcan PANTO_CAN_CHANNEL=vcan0 "${EXTRA_ENV[@]}")
    local rc=0 arg path args=()
    for arg in "${PYTEST_ARGS[@]}"; do   # paths are relative to the caller's folder
        path=${arg%%::*}
        [[ $arg != -* && -e $path ]] && arg=$(realpath "$path")${arg#"$path"}
        args+=("$arg")
    done
    (cd "$PROJECT" && env "${env[@]}" "$HOST_PYTHON" -m pytest -p no:cacheprovider -q \
        "${args[@]}") || rc=$?
    if [[ $rc -eq 0 ]]; then echo "VCAN-HOST-RESULT: PASS (exit 0)"
    else echo "VCAN-HOST-RESULT: FAIL (exit $rc)"; fi
    return "$rc"
}

# ----------------------------------------------------------------------------------------------
# guest build (cached)
# ----------------------------------------------------------------------------------------------
read_list() { sed -e 's/#.*//' -e 's/[[:space:]]//g' -e '/^$/d' "$1"; }

need_tools() {
    local missing=() t
    for t in "$@"; do command -v "$t" >/dev/null 2>&1 || missing+=("$t"); done
    [[ ${#missing[@]} -eq 0 ]] || die "missing host tools: ${missing[*]} (apt-get install" \
        "--no-install-recommends qemu-system-x86 cpio kmod zstd xz-utils)"
}

# Sets KPKG, KVER, DEB_FILES (sorted .deb file names, versions included) from apt's lists.
resolve_packages() {
    KPKG=$(apt-cache depends linux-image-amd64 2>/dev/null \
           | awk '$1 == "Depends:" && $2 ~ /^linux-image-[0-9]/ { print $2; exit }')
    [[ -n $KPKG ]] || return 1
    KVER=${KPKG#linux-image-}
    local empty uris pkgs
    mapfile -t pkgs < <(read_list "$HERE/packages.txt")
    empty=$(mktemp -d)     # --print-uris skips files already present in the current folder
    uris=$(cd "$empty" && apt-get -q -o APT::Sandbox::User=root download --print-uris \
           "$KPKG" "${pkgs[@]}" 2>&1) || { rmdir "$empty"; echo "$uris" >&2; return 1; }
    rmdir "$empty"
    mapfile -t DEB_FILES < <(awk '/^.http/ || /^.file/ { print $2 }' <<<"$uris" | sort)
    [[ ${#DEB_FILES[@]} -gt 1 ]]
}

# Extract the plain ELF vmlinux from a bzImage (xz payload); booting it skips decompression.
extract_vmlinux() {
    "$HOST_PYTHON" - "$1" "$2" <<'PY'
import lzma, sys
data = open(sys.argv[1], 'rb').read()
pos = data.find(b'\xfd7zXZ\x00')
while pos >= 0:
    try:
        out = lzma.LZMADecompressor(format=lzma.FORMAT_XZ).decompress(data[pos:])
    except lzma.LZMAError:
        out = b''
    if out[:4] == b'\x7fELF':
        open(sys.argv[2], 'wb').write(out)
        sys.exit(0)
    pos = data.find(b'\xfd7zXZ\x00', pos + 1)
sys.exit(1)
PY
}

# Unpack the kernel package: vmlinux (or the bzImage) to $3, the needed module folders under
# $2, and the list of module files (dependencies resolved by the host's kmod) to $2/modfiles.
prepare_kernel() {
    local kdeb=$1 kdir=$2 kernel=$3 mods=lib/modules/$KVER
    set -e
    dpkg-deb --fsys-tarfile "$kdeb" | tar -x -C "$kdir" --wildcards \
        "./boot/vmlinuz-$KVER" "./$mods/modules.order" "./$mods/modules.builtin*" \
        "./$mods/kernel/net/can" "./$mods/kernel/drivers/net/can" "./$mods/kernel/drivers/virtio" \
        "./$mods/kernel/net/9p" "./$mods/kernel/fs/9p" "./$mods/kernel/fs/netfs" \
        "./$mods/kernel/fs/fscache"
    if extract_vmlinux "$kdir/boot/vmlinuz-$KVER" "$kernel"; then
        echo "kernel: plain ELF vmlinux extracted"
    else
        echo "kernel: no xz payload found, booting the compressed bzImage"
        cp "$kdir/boot/vmlinuz-$KVER" "$kernel"
    fi
    depmod -b "$kdir" "$KVER"
    modprobe -a -d "$kdir" -S "$KVER" --show-depends "${GUEST_MODULES[@]}" \
        | awk '$1 == "insmod" { print $2 }' | sort -u > "$kdir/modfiles"
    [[ -s $kdir/modfiles ]] || { echo "module resolution found nothing"; return 1; }
}

BUILD_WORK='' BUILD_PIDS=()
build_cleanup() {  # on error: stop the background jobs, drop the half-built folder
    set +e
    [[ ${#BUILD_PIDS[@]} -gt 0 ]] && { kill "${BUILD_PIDS[@]}" 2>/dev/null; wait 2>/dev/null; }
    [[ -n $BUILD_WORK ]] || return 0
    umount "$BUILD_WORK/root/dev" 2>/dev/null || true
    rm -rf "$BUILD_WORK"
}

# Download the listed .debs that are not in the deb cache yet (apt-get download, by version).
download_debs() {
    local debs=$CACHE_ROOT/debs want=() f name ver
    mkdir -p "$debs"
    for f in "${DEB_FILES[@]}"; do
        [[ -s $debs/$f ]] && continue
        name=${f%%_*}; ver=${f#*_}; ver=${ver%_*}; ver=${ver//%3a/:}
        want+=("$name=$ver")
    done
    [[ ${#want[@]} -gt 0 ]] || return 0
    log "downloading ${#want[@]} Debian packages"
    (cd "$debs" && apt-get -q -o APT::Sandbox::User=root download "${want[@]}" >/dev/null) \
        || return 1
    for f in "${DEB_FILES[@]}"; do [[ -s $debs/$f ]] || return 1; done
}

build_guest() {  # $1 = output folder (created); uses KPKG KVER DEB_FILES and the deb cache
    local out=$1 debs=$CACHE_ROOT/debs work f
    work=$(mktemp -d "$CACHE_ROOT/build.XXXXXX")
    BUILD_WORK=$work
    trap build_cleanup EXIT
    local t0=$SECONDS

    # 1. kernel (in the background, it is the slowest unpack): vmlinux + the modules we need
    local kdir=$work/kernel mods=lib/modules/$KVER kpid
    mkdir -p "$kdir" "$work/out"
    prepare_kernel "$debs/$(printf '%s\n' "${DEB_FILES[@]}" | grep "^${KPKG}_")" "$kdir" \
        "$work/out/kernel" > "$kdir/log" 2>&1 &
    kpid=$!
    BUILD_PIDS+=("$kpid")
    log "  [$((SECONDS - t0))s] unpacking the kernel and the userland"

    # 2. PyPI packages, in the background too (cp311 wheels only: pure Python or manylinux,
    #    which Debian's glibc 2.36 runs; old pips do not expand manylinux_2_36 to older tags)
    local root=$work/root ppid_ plats=() m
    local site=$root/usr/local/lib/python3.11/dist-packages
    mkdir -p "$site"
    for m in $(seq 36 -1 5); do plats+=(--platform "manylinux_2_${m}_x86_64"); done
    "$HOST_PYTHON" -m pip install -q --no-compile --disable-pip-version-check \
        --root-user-action=ignore --no-warn-script-location --only-binary=:all: \
        "${plats[@]}" --implementation cp --python-version 3.11 --abi cp311 \
        --target "$site" -r "$HERE/requirements.txt" >"$work/pip.log" 2>&1 &
    ppid_=$!
    BUILD_PIDS+=("$ppid_")
    log "  [$((SECONDS - t0))s] pip: installing $(read_list "$HERE/requirements.txt" | tr '\n' ' ')"

    # 3. userland: unpack every non-kernel .deb into a merged-/usr root
    mkdir -p "$root"/usr/{bin,sbin,lib,lib64} "$root"/{dev,proc,sys,tmp,src,job,run,etc}
    for d in bin sbin lib lib64; do ln -s "usr/$d" "$root/$d"; done
    for f in "${DEB_FILES[@]}"; do
        [[ $f == "${KPKG}_"* ]] && continue
        dpkg-deb --fsys-tarfile "$debs/$f" | tar -x -C "$root" --keep-directory-symlink \
            --exclude='./usr/share/doc/*' --exclude='./usr/share/man/*' \
            --exclude='./usr/share/locale/*' --exclude='./usr/share/lintian/*' \
            --exclude='./usr/lib/x86_64-linux-gnu/gconv/*'
    done
    # busybox applet links (never over a file a package shipped)
    local applet
    while read -r applet; do
        [[ -e $root/$applet || -L $root/$applet ]] && continue
        mkdir -p "$root/$(dirname "$applet")"
        ln -s /bin/busybox "$root/$applet"
    done < <("$root/bin/busybox" --list-full)
    ln -sf python3.11 "$root/usr/bin/python3"
    printf 'root:x:0:0:root:/tmp:/bin/sh\n' > "$root/etc/passwd"
    printf 'root:x:0:\n' > "$root/etc/group"
    printf '127.0.0.1 localhost\n::1 localhost\n' > "$root/etc/hosts"
    rm -rf "$root"/usr/lib/python3.11/{ensurepip,idlelib,tkinter,turtledemo,test}

    wait "$ppid_" || { cat "$work/pip.log" >&2; die "pip install into the guest failed"; }
    rm -rf "${site:?}/bin"
    log "  [$((SECONDS - t0))s] pip done; precompiling .pyc in a chroot"
    # 4. precompile .pyc with the guest's own interpreter (compiling under TCG is slow)
    # a throw-away /dev with null and shm (compileall -j uses multiprocessing semaphores)
    mount -t tmpfs tmpfs "$root/dev" || die "cannot mount a tmpfs in the chroot"
    mknod -m 666 "$root/dev/null" c 1 3
    mkdir -m 1777 "$root/dev/shm"
    local crc=0
    env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin LANG=C.UTF-8 chroot "$root" \
        /usr/bin/python3.11 -m compileall -q -j 0 -x '/(lib2to3|test)/' /usr/lib/python3.11 \
        /usr/lib/python3/dist-packages /usr/local/lib/python3.11/dist-packages \
        >"$work/compileall.log" 2>&1 || crc=$?
    umount "$root/dev"
    [[ $crc -eq 0 ]] || { cat "$work/compileall.log" >&2; die "compileall failed in the chroot"; }
    env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin LANG=C.UTF-8 chroot "$root" \
        /usr/bin/python3 -c 'import can, cantools, pytest, sqlite3, ssl, yaml' \
        || die "the guest interpreter cannot import can/cantools/pytest/yaml"

    wait "$kpid" || { cat "$kdir/log" >&2; die "unpacking the kernel failed"; }
    log "  [$((SECONDS - t0))s] .pyc done, kernel ready; $(cat "$kdir/log")"
    local mod rel modfiles
    modfiles=$(cat "$kdir/modfiles")
    for mod in $modfiles; do
        rel=${mod#"$kdir/$mods/"}
        install -D -m 0644 "$mod" "$root/$mods/$rel"
    done
    cp "$kdir/$mods"/modules.order "$kdir/$mods"/modules.builtin* "$root/$mods/"
    depmod -b "$root" "$KVER"
    log "  [$((SECONDS - t0))s] packing the initramfs"
    # 5. /init + initramfs
    install -m 0755 "$HERE/init.sh" "$root/init"
    mknod -m 600 "$root/dev/console" c 5 1
    (cd "$root" && find . -print0 | LC_ALL=C sort -z \
        | cpio --null -o -H newc --owner=0:0 --quiet) | zstd -q -T0 -6 > "$work/out/initrd.cpio.zst"
    {
        echo "kernel package: $KPKG"
        echo "modules:"; for mod in $modfiles; do echo "  ${mod#"$kdir/$mods/"}"; done
        echo "debs:"; printf '  %s\n' "${DEB_FILES[@]}"
        echo "pip:"; for f in "$site"/*.dist-info; do echo "  ${f##*/}"; done
        echo "built: $(date -u +%FT%TZ) in $((SECONDS - t0)) s"
    } > "$work/out/manifest.txt"
    rm -rf "$out"
    mv "$work/out" "$out"
    rm -rf "$work"
    trap - EXIT
    log "guest built in $((SECONDS - t0)) s: $out ($(du -sh "$out" | cut -f1))"
}

# Sets GUEST to the cache folder matching the resolved packages and build recipe.
guest_key() {
    local key
    key=$( {
        echo "$KPKG"; printf '%s\n' "${DEB_FILES[@]}" "${GUEST_MODULES[@]}"
        cat "$HERE/packages.txt" "$HERE/requirements.txt" "$HERE/init.sh"
        declare -f build_guest prepare_kernel extract_vmlinux
    } | sha256sum | cut -c1-16)
    GUEST=$CACHE_ROOT/guest-$KVER-$key
}

apt_update() {
    log "apt-get update (apt's package lists are missing or out of date)"
    apt-get update -qq >/dev/null || die "apt-get update failed"
}

# Sets GUEST to a folder with kernel + initrd.cpio.zst, building it if needed.
ensure_guest() {
    mkdir -p "$CACHE_ROOT"
    local root=0 updated=0 d
    [[ $(id -u) -eq 0 ]] && root=1
    if ! resolve_packages; then
        # no apt lists: reuse the single cached guest if there is one, else update the lists
        local cached=("$CACHE_ROOT"/guest-*/initrd.cpio.zst)
        if [[ $REBUILD -eq 0 && ${#cached[@]} -eq 1 && -e ${cached[0]} ]]; then
            GUEST=$(dirname "${cached[0]}")
            log "warning: apt lists unavailable; reusing $GUEST unchecked"
            return 0
        fi
        [[ $root -eq 1 ]] || die "cannot resolve the Debian packages (run apt-get update)"
        apt_update; updated=1
        resolve_packages || die "cannot resolve the Debian packages after apt-get update"
    fi
    guest_key
    if [[ $REBUILD -eq 0 && -s $GUEST/kernel && -s $GUEST/initrd.cpio.zst ]]; then
        log "using cached guest $GUEST"
        return 0
    fi
    [[ $root -eq 1 ]] || die "building the guest needs root (chroot, mknod)"
    need_tools apt-get dpkg-deb tar depmod modprobe cpio zstd chroot mknod "$HOST_PYTHON"
    exec 9>"$CACHE_ROOT/.lock"
    flock 9
    if ! download_debs; then
        # stale lists name versions the archive no longer has: update once and re-resolve
        [[ $updated -eq 0 ]] || die "downloading the Debian packages failed"
        apt_update
        resolve_packages || die "cannot resolve the Debian packages after apt-get update"
        guest_key
        download_debs || die "downloading the Debian packages failed"
    fi
    if [[ $REBUILD -eq 1 || ! -s $GUEST/initrd.cpio.zst ]]; then
        rm -rf "$CACHE_ROOT"/build.* 2>/dev/null || true  # left by a killed build
        log "building guest ($KPKG)"
        build_guest "$GUEST"
        # drop other guests and .debs no longer listed
        for d in "$CACHE_ROOT"/guest-*; do [[ $d == "$GUEST" ]] || rm -rf "$d"; done
        for d in "$CACHE_ROOT"/debs/*.deb; do
            printf '%s\n' "${DEB_FILES[@]}" | grep -qxF "$(basename "$d")" || rm -f "$d"
        done
    fi
    flock -u 9
}

# ----------------------------------------------------------------------------------------------
# boot
# ----------------------------------------------------------------------------------------------
sq() { local s=${1//\'/\'\\\'\'}; printf "'%s'" "$s"; }   # single-quote for the guest's sh

run_qemu() {
    need_tools qemu-system-x86_64 timeout
    local job nonce arg path rest abs n=0 guest_args=()
    job=$(mktemp -d)
    # shellcheck disable=SC2064
    trap "rm -rf '$job'" EXIT
    # test paths: inside the project -> /src/...; outside -> copied into the job share
    for arg in "${PYTEST_ARGS[@]}"; do
        path=${arg%%::*}; rest=${arg#"$path"}
        if [[ $arg != -* && -e $path ]]; then
            abs=$(realpath "$path")
            if [[ $abs == "$PROJECT" ]]; then arg=/src$rest
            elif [[ $abs == "$PROJECT"/* ]]; then arg=/src/${abs#"$PROJECT"/}$rest
            else
                n=$((n + 1)); mkdir -p "$job/ext/$n"
                cp -r "$abs" "$job/ext/$n/"
                arg=/job/ext/$n/$(basename "$abs")$rest
            fi
        fi
        guest_args+=("$arg")
    done
    nonce=$(od -An -N8 -tx8 /dev/urandom | tr -d ' \n')
    echo "$nonce" > "$job/nonce"
    {
        echo "export COLUMNS=120 PY_COLORS=0"
        for arg in "${GUEST_ENV[@]}" "${EXTRA_ENV[@]}"; do
            echo "export ${arg%%=*}=$(sq "${arg#*=}")"
        done
        printf 'set -- '; for arg in "${guest_args[@]}"; do printf '%s ' "$(sq "$arg")"; done; echo
        if [[ $SHELL_MODE -eq 1 ]]; then
            echo 'echo "VCAN-GUEST: interactive shell; the test command would be:"'
            echo 'echo "  python3 -m pytest -p no:cacheprovider -q $*"'
            echo 'echo "VCAN-GUEST: exit the shell to power off (its exit status is the result)"'
            echo 'exec setsid cttyhack sh -i'
        else
            echo 'echo "VCAN-GUEST: python3 -m pytest -p no:cacheprovider -q $*"'
            echo 'exec python3 -m pytest -p no:cacheprovider -q "$@"'
        fi
    } > "$job/job.sh"
    chmod -R a+rX "$job"

    # -nodefaults -nic none: the guest gets NO network device (it sees only lo and vcan0)
    # shellcheck disable=SC2054
    local qemu=(qemu-system-x86_64 -accel tcg -M q35 -smp 1 -m 512
        -nodefaults -no-user-config -nic none -display none -no-reboot
        -serial stdio -device isa-debug-exit,iobase=0xf4,iosize=0x04
        -kernel "$GUEST/kernel" -initrd "$GUEST/initrd.cpio.zst"
        -append "console=ttyS0 panic=-1 $KERNEL_ARGS"
        -fsdev "local,id=src,path=$PROJECT,security_model=none,readonly=on"
        -device virtio-9p-pci,fsdev=src,mount_tag=src
        -fsdev "local,id=job,path=$job,security_model=none,readonly=on"
        -device virtio-9p-pci,fsdev=job,mount_tag=job)
    if [[ $SHELL_MODE -eq 1 ]]; then
        log "booting qemu with an interactive shell (no timeout)"
        "${qemu[@]}" || true
        return 0
    fi
    local console=$job/console.log rc=0 t0=$SECONDS
    log "booting qemu (TCG, no network device, timeout ${TIMEOUT}s)"
    set +e
    timeout -k 10 "$TIMEOUT" "${qemu[@]}" </dev/null 2>&1 | sed -u 's/\r$//' | tee "$console"
    rc=${PIPESTATUS[0]}
    set -e
    cp "$console" "$CACHE_ROOT/last-console.log" 2>/dev/null || true
    console=$CACHE_ROOT/last-console.log
    local secs=$((SECONDS - t0))
    local pass_line="VCAN-GUEST-RESULT: PASS (exit 0) nonce=$nonce"
    if [[ $rc -eq 1 ]] && grep -qxF "$pass_line" "$job/console.log"; then
        log "PASS: tests passed in the qemu guest (${secs}s boot+test)"
        return 0
    fi
    case $rc in
        124|137) log "FAIL: qemu timed out after ${TIMEOUT}s" ;;
        0) log "FAIL: the guest powered off or panicked without a result" ;;
        1) log "FAIL: qemu exited 1 but the console lacks this run's pass line" ;;
        *) if (( rc % 2 == 1 )); then log "FAIL: guest test run exited $(( (rc - 1) / 2 ))"
           else log "FAIL: qemu exited $rc"; fi ;;
    esac
    log "console log: $console"
    return 1
}

# ----------------------------------------------------------------------------------------------
if [[ $MODE == direct ]] || { [[ $MODE == auto ]] && host_vcan_ready; }; then
    if [[ $MODE == direct ]]; then host_vcan_ready || die "--direct: no vcan0 on this host"; fi
    run_direct
    exit $?
fi
ensure_guest
[[ $BUILD_ONLY -eq 1 ]] && { log "guest ready: $GUEST"; exit 0; }
run_qemu
