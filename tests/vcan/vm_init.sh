#!/bin/busybox sh
# PID 1 of the vcan test VM (packed into the initramfs by run_in_vcan.sh).
#
# busybox sh, not bash: the initramfs holds only a static busybox, the kernel
# modules listed in /modules.load and this file. Everything else (bash, ip,
# cansend, the project's binaries) comes from the HOST root filesystem, which
# qemu exports read-only over 9p; we chroot into it.
#
# Protocol with the host (run_in_vcan.sh):
#   kernel cmdline  pea.scratch=DIR  an empty dir of the host root to put a tmpfs on
#   9p tag "host"   host /, mounted read-only at /newroot
#   9p tag "job"    host job dir (writable), mounted at /newroot$DIR/pea-vcan-job;
#                   holds job.sh (what to run), rw.list ("TAG PATH" lines of
#                   extra writable shares) and receives booted (once mounted),
#                   stdout, stderr, rc.
# On any failure we print a PEA-VCAN-INIT-ERROR line on the serial console
# (the host shows the console log when no rc file appears) and power off.

/bin/busybox mkdir -p /bin /proc /sys /dev /newroot
/bin/busybox --install -s /bin
export PATH=/bin

# The initramfs has no /dev/console node (building one needs mknod), so get
# our stdio from devtmpfs before printing anything.
mount -t devtmpfs devtmpfs /dev
exec </dev/console >/dev/console 2>&1
mount -t proc proc /proc
mount -t sysfs sysfs /sys

die() {
    echo "PEA-VCAN-INIT-ERROR: $*"
    sync
    poweroff -f
    sleep 10
    exit 1   # PID 1 exiting panics; panic=-1 + qemu -no-reboot then ends qemu
}

# Modules in dependency order (computed on the host from modules.dep).
while read -r m; do
    [ -n "$m" ] || continue
    insmod "/modules/$m" || die "insmod $m failed"
done </modules.load

scratch=$(sed -n 's/.*pea\.scratch=\([^ ]*\).*/\1/p' /proc/cmdline)
[ -n "$scratch" ] || die "no pea.scratch= on the kernel command line"

# Large msize = fewer 9p round trips (each is a slow VM exit under TCG).
p9="trans=virtio,version=9p2000.L,msize=512000"

mount -t 9p -o "$p9,ro,cache=loose" host /newroot || die "mounting host root over 9p failed"
[ -d "/newroot$scratch" ] || die "scratch dir $scratch does not exist in the host root"
mount -t tmpfs -o mode=0755 scratch "/newroot$scratch" || die "tmpfs on $scratch failed"
job="$scratch/pea-vcan-job"
mkdir -p "/newroot$job" "/newroot$scratch/tmp"
chmod 1777 "/newroot$scratch/tmp"
mount -t 9p -o "$p9,cache=mmap" job "/newroot$job" || die "mounting the job share failed"
: >"/newroot$job/booted"   # the host's boot watchdog waits for this

mount -t proc proc /newroot/proc || die "proc in chroot"
mount -t sysfs sysfs /newroot/sys || die "sysfs in chroot"
mount -t devtmpfs devtmpfs /newroot/dev || die "devtmpfs in chroot"
mkdir -p /newroot/dev/pts /newroot/dev/shm
mount -t devpts devpts /newroot/dev/pts || true
mount -t tmpfs -o mode=1777 shm /newroot/dev/shm || true

# Extra writable host dirs (by default the caller's working directory, e.g. a
# ctest build dir), mounted at their own path over the read-only root.
if [ -f "/newroot$job/rw.list" ]; then
    while read -r tag path; do
        [ -n "$tag" ] || continue
        mkdir -p "/newroot$path" 2>/dev/null || true
        mount -t 9p -o "$p9,cache=mmap" "$tag" "/newroot$path" || die "mounting writable share $path failed"
    done <"/newroot$job/rw.list"
fi

# env -i: the kernel hands PID 1 a few variables of its own; job.sh exports
# exactly what the host asked for.
chroot /newroot /usr/bin/env -i /bin/bash "$job/job.sh"
rc=$?
echo "$rc" >"/newroot$job/rc"
echo "PEA-VCAN-RC=$rc"
sync
poweroff -f
sleep 10
exit "$rc"
