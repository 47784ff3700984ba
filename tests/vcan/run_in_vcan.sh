#!/usr/bin/env bash
# run_in_vcan.sh CMD [ARGS...]
#
# Run CMD where a virtual CAN interface vcan0 exists and is up, and exit with
# CMD's exit code. Used by the CAN-bridge tests through ctest (label "vcan").
#
# Tried in this order (the one used is printed on stderr):
#   1. netns: the host kernel can create vcan -> run CMD in a fresh network
#      namespace (unshare -n) holding lo + vcan0. Fast, nothing to download.
#   2. qemu VM: the host kernel has no CAN (the case on our CI machines) -> boot
#      a Debian kernel that has vcan as a module under qemu TCG with a tiny
#      busybox initramfs; the VM mounts the host root read-only over 9p and
#      chroots into it, so CMD is the host's own binary/script. stdout, stderr
#      and the exit code come back through a second, writable 9p share.
#   3. neither -> print why and how to fix it, exit 77 (ctest SKIP_RETURN_CODE).
#
# Environment:
#   PEA_VCAN_MODE      auto (default) | netns | vm    force one path (no fallback)
#   PEA_VCAN_TIMEOUT   seconds before the VM is killed (default 300)
#   PEA_VCAN_BOOT_TIMEOUT / PEA_VCAN_BOOT_ATTEMPTS   a VM whose init has not started
#                      within this many seconds (default 90) is killed and booted
#                      again, up to this many times in all (default 2)
#   PEA_VCAN_CACHE     kernel/initramfs cache (default $XDG_CACHE_HOME/pea-hil/vcan-vm
#                      or ~/.cache/pea-hil/vcan-vm)
#   PEA_VCAN_PASS_ENV  space/comma separated names of extra variables to pass into
#                      the VM (PATH, HOME, USER, LOGNAME, LANG, LC_ALL, TZ always are)
#   PEA_VCAN_RW_DIRS   colon separated host dirs that are writable inside the VM
#                      (default: the current directory; the rest of / is read-only)
#   PEA_VCAN_KEEP      1 = keep the VM's job dir (console log etc.) for debugging
#   PEA_VCAN_QEMU_CPUS / PEA_VCAN_QEMU_MEM   VM size (default 2 CPUs, 1024 MiB)
#   PEA_VCAN_KERNEL_ARGS  extra kernel command line, e.g. 'loglevel=7' to debug boot
# Inside, PEA_VCAN_MODE is set to netns or vm, and TMPDIR points to a writable dir.
#
# Special use: run_in_vcan.sh --prepare-vm   only fill the VM cache (setup/CI).
set -euo pipefail

SCRIPT_DIR=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)
SELF="$SCRIPT_DIR/$(basename "${BASH_SOURCE[0]}")"
SKIP=77

log() { echo "vcan: $*" >&2; }
die() { log "ERROR: $*"; exit 1; }
skip() {
    # Loud on purpose: a skipped CAN test must not look like a passing one.
    {
        echo "vcan: ================================================================"
        echo "vcan: SKIP: no way to get a vcan0 interface on this machine."
        local line
        for line in "$@"; do echo "vcan:   $line"; done
        echo "vcan: ================================================================"
    } >&2
    exit "$SKIP"
}

# Set up lo and vcan0 in the current (fresh) network namespace. Shared by the
# netns path and, as text, by the VM's job script. lo gets multicast + a
# 224/4 route so LCM's udpm transport also works inside the isolated namespace.
VCAN_SETUP='
ip link set lo up
ip link set lo multicast on 2>/dev/null || true
ip route add 224.0.0.0/4 dev lo 2>/dev/null || true
ip link add dev vcan0 type vcan || { echo "vcan: could not create vcan0" >&2; exit 125; }
ip link set vcan0 up || { echo "vcan: could not bring vcan0 up" >&2; exit 125; }
'

# --- internal: second half of the netns path (we are inside unshare -n) -------
if [[ "${1:-}" == "--inside-netns" ]]; then
    shift
    eval "$VCAN_SETUP"
    export PEA_VCAN_MODE=netns
    exec "$@"
fi

# --- 1. native network namespace ---------------------------------------------
# Prints the unshare flavour that can create vcan, or fails.
netns_probe() {
    command -v unshare >/dev/null && command -v ip >/dev/null || return 1
    # The module may just not be loaded yet; quiet because it is normal to fail.
    modprobe -q vcan 2>/dev/null || true
    local u
    for u in "-n" "-rn"; do   # -rn: user namespace, for non-root developers
        if unshare $u -- ip link add dev vcan0 type vcan 2>/dev/null; then
            printf "%s\n" "$u"   # not echo: echo would eat "-n"
            return 0
        fi
    done
    return 1
}

run_netns() {
    local u=$1; shift
    log "running in netns"
    exec unshare "$u" -- "$SELF" --inside-netns "$@"
}

# --- 2. qemu VM ----------------------------------------------------------------
CACHE=${PEA_VCAN_CACHE:-${XDG_CACHE_HOME:-${HOME:-/root}/.cache}/pea-hil/vcan-vm}
KPKG_RE='^linux-image-6\.1\.0-[0-9]+-amd64-unsigned$'
# Modules the VM needs (with their modules.dep closure). Required ones fail the
# build of the initramfs; optional ones are handy for future tests (BCM, gateway,
# vxcan pairs, netem delay/loss on CAN) and are skipped if a kernel lacks them.
MODS_REQUIRED="virtio_pci 9pnet_virtio 9p can can-raw vcan"
MODS_OPTIONAL="can-bcm can-gw vxcan sch_netem"

vm_tools_missing() {
    local missing=() t
    for t in qemu-system-x86_64 cpio gzip depmod; do
        command -v "$t" >/dev/null || missing+=("$t")
    done
    [[ -x /bin/busybox ]] || missing+=("/bin/busybox (busybox-static)")
    echo "${missing[*]}"
}

# Newest complete kernel already in the cache, as its version string.
cached_kernel() {
    local d
    d=$(ls -d "$CACHE"/kernel-*/ 2>/dev/null | sort -V | while read -r k; do
            [[ -f "$k/.complete" ]] && echo "$k"; done | tail -n 1)
    [[ -n "$d" ]] && basename "$d" | sed 's/^kernel-//'
}

# Download + extract the kernel package; keep only vmlinuz and the modules we
# need (the full extraction is ~400 MB). Called with the cache lock held.
fetch_kernel() {
    if ! command -v apt-get >/dev/null || ! command -v dpkg-deb >/dev/null; then
        skip "the VM needs a Debian kernel package, but apt-get/dpkg-deb are missing." \
             "Run the VM path on Debian/Ubuntu, or use a host kernel with CONFIG_CAN_VCAN."
    fi
    log "VM kernel not cached in $CACHE; fetching it (once)"
    # Package lists are needed to find/download the package; only done here,
    # i.e. when the cache is empty.
    if ! apt-get update -qq >/dev/null 2>&1; then
        log "warning: 'apt-get update' failed (not root?); trying the current package lists"
    fi
    local pkg
    pkg=${PEA_VCAN_KERNEL_PKG:-$(apt-cache search --names-only "$KPKG_RE" 2>/dev/null |
                                 awk '{print $1}' | sort -V | tail -n 1)}
    [[ -n "$pkg" ]] || skip "no Debian package matching $KPKG_RE found with apt-cache search." \
        "Run 'apt-get update' (as root) or set PEA_VCAN_KERNEL_PKG to a kernel package name."
    local kver=${pkg#linux-image-}; kver=${kver%-unsigned}
    local tmp; tmp=$(mktemp -d "$CACHE/.fetch.XXXXXX")
    # apt-get download as root warns that _apt cannot write here; harmless.
    if ! (cd "$tmp" && apt-get download "$pkg" >"$tmp/apt.log" 2>&1); then
        cat "$tmp/apt.log" >&2; rm -rf "$tmp"
        skip "could not download $pkg (see apt output above)." "Check network access to the Debian archive."
    fi
    dpkg-deb -x "$tmp"/*.deb "$tmp/root"
    depmod -b "$tmp/root" "$kver"
    local mdir="$tmp/root/lib/modules/$kver"
    [[ -f "$tmp/root/boot/vmlinuz-$kver" && -f "$mdir/modules.dep" ]] ||
        die "unexpected layout of $pkg (no boot/vmlinuz-$kver or modules.dep)"

    local out="$tmp/kernel-$kver"
    mkdir -p "$out/modules"
    cp "$tmp/root/boot/vmlinuz-$kver" "$out/vmlinuz"
    # Resolve load order: for each wanted module, its deps as listed in
    # modules.dep reversed (that is what modprobe does), then itself; no dups.
    local order=() m line paths p
    for m in $MODS_REQUIRED $MODS_OPTIONAL; do
        line=$(grep -E "(^|/)$m\.ko(\.xz|\.zst|\.gz)?:" "$mdir/modules.dep" || true)
        if [[ -z "$line" ]]; then
            if [[ " $MODS_REQUIRED " == *" $m "* ]]; then
                rm -rf "$tmp"; die "kernel $kver has no module $m (needed for the vcan VM)"
            fi
            log "note: kernel $kver has no optional module $m"; continue
        fi
        # "a.ko: d1.ko d2.ko" -> d2 d1 a
        paths=$(echo "$line" | tr -d ':' | awk '{for (i = NF; i > 1; i--) print $i; print $1}')
        for p in $paths; do
            [[ " ${order[*]-} " == *" $p "* ]] || order+=("$p")
        done
    done
    : >"$out/modules.load"
    for p in "${order[@]}"; do
        local base; base=$(basename "$p")
        cp "$mdir/$p" "$out/modules/$base"
        # busybox insmod wants plain .ko files
        case "$base" in
            *.ko.xz)  xz -d "$out/modules/$base";  base=${base%.xz} ;;
            *.ko.zst) zstd -q -d --rm "$out/modules/$base"; base=${base%.zst} ;;
            *.ko.gz)  gzip -d "$out/modules/$base"; base=${base%.gz} ;;
        esac
        echo "$base" >>"$out/modules.load"
    done
    echo "$pkg" >"$out/package"
    touch "$out/.complete"
    rm -rf "$CACHE/kernel-$kver"
    mv "$out" "$CACHE/kernel-$kver"
    rm -rf "$tmp"
    log "cached $pkg ($(wc -l <"$CACHE/kernel-$kver/modules.load") modules)"
}

# Build (or reuse) the initramfs for kernel $1; prints its path. Its name holds
# a hash of everything that goes in, so editing vm_init.sh rebuilds it.
build_initramfs() {
    local kver=$1 kdir="$CACHE/kernel-$1"
    local hash
    hash=$(cat "$SCRIPT_DIR/vm_init.sh" "$kdir/modules.load" /bin/busybox | sha256sum | cut -c1-16)
    local img="$CACHE/initramfs-$kver-$hash.cpio.gz"
    if [[ ! -f "$img" ]]; then
        local st; st=$(mktemp -d "$CACHE/.initramfs.XXXXXX")
        mkdir -p "$st/bin" "$st/modules"
        cp /bin/busybox "$st/bin/busybox"
        cp "$SCRIPT_DIR/vm_init.sh" "$st/init"
        chmod 755 "$st/init" "$st/bin/busybox"
        cp "$kdir/modules/"*.ko "$st/modules/"
        cp "$kdir/modules.load" "$st/modules.load"
        (cd "$st" && find . -mindepth 1 -print0 | LC_ALL=C sort -z |
            cpio --null -o -H newc --quiet --owner=0:0) | gzip -1 >"$img.tmp.$$"
        mv "$img.tmp.$$" "$img"
        rm -rf "$st"
        # Old images of this kernel are dead weight.
        find "$CACHE" -maxdepth 1 -name "initramfs-$kver-*.cpio.gz" ! -name "$(basename "$img")" -delete
    fi
    echo "$img"
}

# Make sure kernel + initramfs are cached; sets KVER and INITRD. Skips (77) if
# the VM path is impossible.
prepare_vm() {
    local missing; missing=$(vm_tools_missing)
    [[ -z "$missing" ]] || skip "host kernel cannot create vcan, and the qemu VM fallback lacks: $missing" \
        "Fix: run tests/vcan/setup_vm_deps.sh (as root) to install qemu-system-x86 busybox-static" \
        "     can-utils iproute2 kmod cpio and pre-fetch the VM kernel,"\
        "  or use a host kernel with CONFIG_CAN_VCAN (then 'modprobe vcan')."
    [[ "$(uname -m)" == x86_64 ]] || skip "the VM fallback only supports x86_64 hosts (this is $(uname -m))."
    mkdir -p "$CACHE" || skip "cannot create the cache dir $CACHE (set PEA_VCAN_CACHE)."
    # ctest may start several vcan tests at once: serialize filling the cache.
    exec 9>"$CACHE/.lock"
    flock 9
    # Temp dirs are only made while holding the lock, so any left here come
    # from a run that was killed half-way (a full extraction is ~400 MB).
    rm -rf "$CACHE"/.fetch.* "$CACHE"/.initramfs.* "$CACHE"/initramfs-*.tmp.*
    KVER=$(cached_kernel || true)
    if [[ -z "$KVER" ]]; then
        fetch_kernel
        KVER=$(cached_kernel || true)
        [[ -n "$KVER" ]] || die "kernel fetch finished but nothing usable in $CACHE"
    fi
    INITRD=$(build_initramfs "$KVER")
    flock -u 9
    exec 9>&-
}

# Is dir $1 equal to or an ancestor of path $2?
is_ancestor() { [[ "$2" == "$1" || "$2" == "$1"/* ]]; }

run_vm() {
    prepare_vm

    # Resolve CMD now, on the host, to fail fast instead of booting a VM for a
    # typo. A bare name not in PATH may be a script next to this one
    # (run_in_vcan.sh smoke_test.sh).
    local cmd=$1; shift
    if [[ "$cmd" != */* ]] && ! command -v "$cmd" >/dev/null && [[ -f "$SCRIPT_DIR/$cmd" ]]; then
        cmd="$SCRIPT_DIR/$cmd"
    fi
    if [[ "$cmd" == */* ]]; then
        [[ -e "$cmd" ]] || { log "ERROR: command not found: $cmd"; exit 127; }
    else
        command -v "$cmd" >/dev/null || { log "ERROR: command not found in PATH: $cmd"; exit 127; }
    fi

    local cwd; cwd=$(pwd -P)

    # Writable host dirs inside the VM (default: the working dir, so tests can
    # write outputs next to them as they would natively).
    local rw_dirs=() d
    local IFS_save=$IFS; IFS=:
    for d in ${PEA_VCAN_RW_DIRS-$cwd}; do
        [[ -n "$d" && -d "$d" ]] || continue
        d=$(cd "$d" && pwd -P)
        [[ "$d" != / ]] || { log "warning: not making / writable in the VM"; continue; }
        rw_dirs+=("$d")
    done
    IFS=$IFS_save

    # Pick the scratch dir of the host root to cover with a tmpfs in the VM. It
    # must not hide anything the command needs: the checkout (CI clones may be
    # under /tmp), the cwd, the command, absolute-path arguments, rw dirs.
    local needed=("$SCRIPT_DIR" "$cwd" "${rw_dirs[@]}") a
    [[ "$cmd" == /* ]] && needed+=("$cmd")
    for a in "$@"; do [[ "$a" == /* && -e "$a" ]] && needed+=("$a"); done
    local scratch="" c n ok
    for c in /tmp /run /mnt /media /srv /var/tmp; do
        [[ -d "$c" && ! -L "$c" ]] || continue
        ok=1
        for n in "${needed[@]}"; do is_ancestor "$c" "$n" && { ok=0; break; }; done
        [[ $ok == 1 ]] && { scratch=$c; break; }
    done
    [[ -n "$scratch" ]] || skip "no dir among /tmp /run /mnt /media /srv /var/tmp can hold the VM's scratch tmpfs" \
        "without hiding the checkout or the command (${needed[*]})."
    local vjob="$scratch/pea-vcan-job"   # the job dir, as the VM sees it

    local job; job=$(mktemp -d "${TMPDIR:-/tmp}/pea-vcan-job.XXXXXX")
    chmod 755 "$job"
    QEMU_PID=""
    JOB_DIR=$job
    trap 'vm_cleanup' EXIT
    trap 'log "interrupted; stopping the VM"; exit 130' INT TERM HUP

    # Variables to pass. PEA_VCAN_PASS_ENV may use spaces or commas.
    local names=(PATH HOME USER LOGNAME LANG LC_ALL TZ) v
    for v in ${PEA_VCAN_PASS_ENV:+${PEA_VCAN_PASS_ENV//,/ }}; do names+=("$v"); done
    {
        echo "#!/bin/bash"
        echo "# Generated by run_in_vcan.sh; runs in the VM's chroot of the host root."
        printf 'exec >%q/stdout 2>%q/stderr\n' "$vjob" "$vjob"
        echo "export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
        echo "$VCAN_SETUP"
        for v in "${names[@]}"; do
            [[ "$v" =~ ^[A-Za-z_][A-Za-z0-9_]*$ ]] || { log "warning: bad name in PEA_VCAN_PASS_ENV: $v"; continue; }
            [[ -n "${!v+x}" ]] && printf 'export %s=%q\n' "$v" "${!v}"
        done
        if [[ $scratch == /tmp ]]; then echo "export TMPDIR=/tmp"
        else printf 'export TMPDIR=%q/tmp\n' "$scratch"; fi
        echo "export PEA_VCAN_MODE=vm"
        printf 'cd %q || exit 125\n' "$cwd"
        printf 'exec'; printf ' %q' "$cmd" "$@"; printf '\n'
    } >"$job/job.sh"
    : >"$job/stdout"; : >"$job/stderr"

    local virtfs=(
        -virtfs "local,path=/,mount_tag=host,security_model=none,readonly=on,multidevs=remap"
        -virtfs "local,path=$job,mount_tag=job,security_model=none,multidevs=remap"
    )
    local i=0
    : >"$job/rw.list"
    for d in "${rw_dirs[@]}"; do
        # qemu's -virtfs option syntax uses commas as separators.
        [[ "$d" != *,* ]] || { log "warning: cannot share a path with a comma: $d"; continue; }
        [[ "$d" != *$'\n'* ]] || continue
        virtfs+=(-virtfs "local,path=$d,mount_tag=rw$i,security_model=none,multidevs=remap")
        echo "rw$i $d" >>"$job/rw.list"
        i=$((i + 1))
    done

    local tmo=${PEA_VCAN_TIMEOUT:-300} boot_tmo=${PEA_VCAN_BOOT_TIMEOUT:-90}
    local attempts=${PEA_VCAN_BOOT_ATTEMPTS:-2} attempt qrc=0 t note=""
    for ((attempt = 1; attempt <= attempts; attempt++)); do
        rm -f "$job/booted" "$job/rc"; : >"$job/stdout"; : >"$job/stderr"
        ((attempt > 1)) && note=" (attempt $attempt of $attempts)"
        log "running in qemu VM (TCG)$note"
        # accel=tcg, not kvm: /dev/kvm exists on our CI machines but KVM guests hang.
        # The serial console goes to a file: it is only shown when something breaks.
        timeout -k 10 "$tmo" qemu-system-x86_64 \
            -machine pc,accel=tcg -smp "${PEA_VCAN_QEMU_CPUS:-2}" -m "${PEA_VCAN_QEMU_MEM:-1024}" \
            -nodefaults -nographic -no-reboot -monitor none -net none \
            -serial "file:$job/console.log" \
            -kernel "$CACHE/kernel-$KVER/vmlinuz" -initrd "$INITRD" \
            -append "console=ttyS0 quiet loglevel=3 panic=-1 pea.scratch=$scratch ${PEA_VCAN_KERNEL_ARGS:-}" \
            "${virtfs[@]}" </dev/null >"$job/qemu.log" 2>&1 &
        QEMU_PID=$!
        # Boot watchdog: the VM's init marks the job share "booted" once it has it
        # (~8 s here). A TCG boot has been seen to hang after the BIOS, silent, in a
        # CI run here: kill such a VM after PEA_VCAN_BOOT_TIMEOUT and boot again.
        for ((t = 0; t < boot_tmo * 2; t++)); do
            [[ -e "$job/booted" ]] && break
            kill -0 "$QEMU_PID" 2>/dev/null || break
            sleep 0.5
        done
        if [[ -e "$job/booted" ]] || ! kill -0 "$QEMU_PID" 2>/dev/null; then
            qrc=0
            wait "$QEMU_PID" || qrc=$?
            QEMU_PID=""
            break
        fi
        log "the VM did not boot within ${boot_tmo}s (PEA_VCAN_BOOT_TIMEOUT); killing it"
        show_console
        kill "$QEMU_PID" 2>/dev/null || true
        wait "$QEMU_PID" 2>/dev/null || true
        QEMU_PID=""
        qrc=124
    done

    # Relay the command's output first, whatever happened.
    cat "$job/stdout"
    cat "$job/stderr" >&2

    if [[ ! -e "$job/booted" && $qrc == 124 ]]; then
        log "ERROR: the VM did not boot in $attempts attempt(s) of ${boot_tmo}s each; the command did not run."
        exit 124
    fi
    if [[ $qrc == 124 || $qrc == 137 ]]; then
        log "ERROR: VM timed out after ${tmo}s (PEA_VCAN_TIMEOUT) and was killed; the command did not finish."
        show_console
        exit 124
    fi
    if [[ ! -s "$job/rc" ]]; then
        log "ERROR: the VM ended (qemu exit $qrc) without reporting the command's exit code."
        [[ -s "$job/qemu.log" ]] && { log "qemu said:"; sed 's/^/vcan:   | /' "$job/qemu.log" >&2; }
        show_console
        exit 1
    fi
    local rc; rc=$(tr -dc 0-9 <"$job/rc")
    [[ "$rc" == 125 ]] && show_console
    exit "${rc:-1}"
}

show_console() {
    [[ -s "$JOB_DIR/console.log" ]] || { log "(serial console log is empty)"; return 0; }
    log "last lines of the VM console:"
    # tr/sed: drop CRs and the terminal escapes that SeaBIOS prints.
    tail -n 40 "$JOB_DIR/console.log" | tr -d '\r' |
        sed 's/\x1b\[[0-9;?]*[A-Za-z]//g; s/\x1bc//g; s/^/vcan:   | /' | awk 1 >&2
}

vm_cleanup() {
    if [[ -n "${QEMU_PID:-}" ]]; then
        kill "$QEMU_PID" 2>/dev/null || true   # timeout(1) passes it on to qemu
        wait "$QEMU_PID" 2>/dev/null || true
    fi
    if [[ "${PEA_VCAN_KEEP:-0}" == 1 ]]; then
        log "kept VM job dir: $JOB_DIR"
    else
        rm -rf "$JOB_DIR"
    fi
}

# --- main ----------------------------------------------------------------------
if [[ "${1:-}" == "--prepare-vm" ]]; then
    prepare_vm
    log "VM cache ready: kernel $KVER, $INITRD"
    exit 0
fi
if [[ $# -lt 1 || "$1" == -h || "$1" == --help ]]; then
    sed -n '2,/^set -euo/p' "$SELF" | sed '$d; s/^# \{0,1\}//' >&2
    exit 2
fi

mode=${PEA_VCAN_MODE:-auto}
case "$mode" in
    auto)
        if u=$(netns_probe); then run_netns "$u" "$@"; fi
        run_vm "$@" ;;
    netns)
        u=$(netns_probe) || skip "PEA_VCAN_MODE=netns, but this kernel cannot create vcan in a network namespace" \
            "(needs CONFIG_CAN_VCAN and 'modprobe vcan'). Unset PEA_VCAN_MODE to allow the qemu VM."
        run_netns "$u" "$@" ;;
    vm) run_vm "$@" ;;
    *) die "PEA_VCAN_MODE must be auto, netns or vm (got '$mode')" ;;
esac
