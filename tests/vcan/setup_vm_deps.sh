#!/usr/bin/env bash
# Install what tests/vcan/run_in_vcan.sh needs, and pre-fetch the VM kernel into
# its cache, so that the vcan tests do not skip. Idempotent: when everything is
# there it only checks (well under a second) and touches no network.
# Called from the project's setup and CI; safe to run by hand (as root).
#
# Environment: PEA_VCAN_CACHE as for run_in_vcan.sh; PEA_VCAN_NO_PREFETCH=1
# installs the packages only.
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)

# qemu-system-x86: the VM (TCG); busybox-static: the initramfs' only program;
# can-utils: cansend/candump for tests; iproute2: ip link add ... type vcan;
# kmod: modprobe/depmod; cpio: packing the initramfs.
PKGS=(qemu-system-x86 busybox-static can-utils iproute2 kmod cpio)

missing=()
for p in "${PKGS[@]}"; do
    status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
    [[ "$status" == "install ok installed" ]] || missing+=("$p")
done

if ((${#missing[@]})); then
    echo "setup_vm_deps: installing ${missing[*]}"
    if [[ $(id -u) != 0 ]]; then
        echo "setup_vm_deps: ERROR: need root to install: ${missing[*]}" >&2
        echo "setup_vm_deps:   run: sudo apt-get install --no-install-recommends ${missing[*]}" >&2
        exit 1
    fi
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    # No recommends: qemu's GUI, OVMF etc. are not used (-nographic, SeaBIOS).
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
    echo "setup_vm_deps: packages present (${PKGS[*]})"
fi

if [[ "${PEA_VCAN_NO_PREFETCH:-0}" != 1 ]]; then
    # Downloads the kernel package only if it is not cached yet, then builds
    # the initramfs (both reused by every later run).
    "$HERE/run_in_vcan.sh" --prepare-vm
fi
