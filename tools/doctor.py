#!/usr/bin/env python3
"""./hil doctor: checks what pea-hil needs from this machine and says what to fix.

Exit status: 0 when nothing fails (warnings allowed), 1 when a check fails."""
import ctypes
import os
import resource
import shutil
import subprocess
import sys
import time

results = []


def report(level, what, detail, fix=""):
    results.append(level)
    print(f"[{level:4}] {what}: {detail}")
    if fix:
        print(f"       fix: {fix}")


def read(path):
    try:
        with open(path) as f:
            return f.read().strip()
    except OSError:
        return None


def check_multicast():
    route = subprocess.run(["ip", "route", "get", "239.255.76.67"], capture_output=True, text=True)
    if route.returncode != 0:
        report("FAIL", "multicast route", "no route to 239.255.76.67 (LCM's default group)",
               "ip route add 224.0.0.0/4 dev lo   (one machine)  or  dev <LAN interface> (several)")
        return
    dev = route.stdout.split(" dev ")[1].split()[0] if " dev " in route.stdout else "?"
    try:
        import lcm
        url = os.environ.get("LCM_DEFAULT_URL") or None
        lcm.LCM(url) if url else lcm.LCM()
        report("OK", "multicast route", f"239.255.76.67 via {dev}; LCM's self-test passed")
    except Exception as e:  # lcm raises a plain RuntimeError/IOError
        report("FAIL", "multicast route", f"via {dev}, but LCM could not start: {e}",
               "ip route add 224.0.0.0/4 dev lo  (and check the firewall allows UDP multicast)")


def check_ttl():
    url = os.environ.get("LCM_DEFAULT_URL", "")
    ttl = url.split("ttl=")[1].split("&")[0] if "ttl=" in url else "0"
    if ttl == "0":
        report("OK", "LCM ttl", f"{'LCM_DEFAULT_URL=' + url if url else 'LCM default'}: ttl=0, "
               "traffic stays on this machine",
               "" if not url else "")
        print("       for nodes on several hosts: export LCM_DEFAULT_URL='udpm://239.255.76.67:7667?ttl=1'")
    elif ttl == "1":
        report("OK", "LCM ttl", f"{url}: ttl=1, the local network")
    else:
        report("WARN", "LCM ttl", f"{url}: ttl={ttl} crosses routers", "use ttl=1 on a lab network")


def check_rmem():
    rmem = read("/proc/sys/net/core/rmem_max")
    want = 4 << 20
    if rmem is None:
        report("WARN", "socket receive buffer", "cannot read /proc/sys/net/core/rmem_max")
    elif int(rmem) < want:
        report("WARN", "socket receive buffer", f"rmem_max {int(rmem)} bytes < {want} the logger asks for",
               f"sysctl -w net.core.rmem_max={2 * want}  (and in /etc/sysctl.d/ to keep it)")
    else:
        report("OK", "socket receive buffer", f"rmem_max {int(rmem)} bytes")


def check_can():
    if os.path.isdir("/sys/module/can") or os.path.isdir("/sys/module/vcan"):
        report("OK", "CAN", "the kernel has SocketCAN loaded")
        return
    probe = subprocess.run(["modprobe", "-n", "vcan"], capture_output=True, text=True) \
        if shutil.which("modprobe") else None
    if probe is not None and probe.returncode == 0:
        report("OK", "CAN", "vcan module available (modprobe vcan)")
        return
    qemu = shutil.which("qemu-system-x86_64")
    report("WARN", "CAN", "this kernel has no SocketCAN: real boards cannot be used here; "
           + ("the vcan tests run in a qemu VM instead (tests/vcan)" if qemu else "and qemu is missing"),
           "on the HIL machine use a kernel with CAN (Debian's has it: modprobe can_raw vcan)"
           + ("" if qemu else "; apt-get install qemu-system-x86 for the vcan tests"))


def check_clock():
    src = read("/sys/devices/system/clocksource/clocksource0/current_clocksource")
    if src in ("tsc", "arch_sys_counter"):
        report("OK", "clock source", src)
    elif src is None:
        report("WARN", "clock source", "unknown (no sysfs clocksource)")
    else:
        avail = read("/sys/devices/system/clocksource/clocksource0/available_clocksource") or ""
        report("WARN", "clock source", f"{src} (available: {avail}); slower and coarser than tsc",
               "echo tsc > /sys/devices/system/clocksource/clocksource0/current_clocksource"
               if "tsc" in avail else "a VM's paravirtual clock is acceptable; expect more jitter")


def check_realtime():
    try:
        old = os.sched_getscheduler(0), os.sched_getparam(0)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, old[0], old[1])
        report("OK", "real-time scheduling", "SCHED_FIFO permitted")
    except PermissionError:
        report("WARN", "real-time scheduling", "SCHED_FIFO not permitted: real-time runs are best effort",
               "run as root, or grant rtprio in /etc/security/limits.d/ (e.g. '@realtime - rtprio 90')")
    soft, _hard = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    libc = ctypes.CDLL(None, use_errno=True)
    MCL_CURRENT, MCL_FUTURE = 1, 2
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
        libc.munlockall()
        report("OK", "memory locking", "mlockall permitted")
    else:
        report("WARN", "memory locking", f"mlockall refused (RLIMIT_MEMLOCK {soft})",
               "ulimit -l unlimited, or '@realtime - memlock unlimited' in limits.d")


def check_stalls(seconds=1.0):
    """Spins for `seconds` and finds the gaps of 1 ms or more (a 1 kHz period) in which
    this thread's CPU-time clock advanced too: the guest believed it ran, so the time was
    taken from the whole machine (a VM's host), not by this machine's scheduler."""
    stalls, stalled_ns, longest_ns = 0, 0, 0
    end = time.monotonic_ns() + int(seconds * 1e9)
    prev, prev_cpu = time.monotonic_ns(), time.thread_time_ns()
    while prev < end:
        now, cpu = time.monotonic_ns(), time.thread_time_ns()
        gap = now - prev
        if gap >= 1_000_000 and cpu - prev_cpu >= gap * 9 // 10:
            stalls, stalled_ns, longest_ns = stalls + 1, stalled_ns + gap, max(longest_ns, gap)
        prev, prev_cpu = now, cpu
    if stalls == 0:
        report("OK", "machine stalls", f"none of 1 ms or more in {seconds:g} s of spinning")
    else:
        report("WARN", "machine stalls",
               f"{stalls} of 1 ms or more in {seconds:g} s of spinning ({100 * stalled_ns / (seconds * 1e9):.1f} % "
               f"of the time, the longest {longest_ns / 1e6:.1f} ms): a 1 kHz real-time loop will miss deadlines "
               "here whatever it does (the host of this VM takes its cores)",
               "run real-time loops on bare metal, or on a VM with dedicated, unshared cores")
    poll_ns = read("/sys/module/haltpoll/parameters/guest_halt_poll_ns")
    if poll_ns == "0":
        print("       guest halt polling is off: waking a sleeping core is slow in this VM (~50 us measured in one);"
              "\n       for a low-latency loop: echo 200000 > /sys/module/haltpoll/parameters/guest_halt_poll_ns,"
              "\n       or --busy-poll-us with a core per node (deploy/README.md)")


def main():
    print("pea-hil doctor: this machine, for running the nodes\n")
    for check in (check_multicast, check_ttl, check_rmem, check_can, check_clock, check_realtime,
                  check_stalls):
        check()
    fails, warns = results.count("FAIL"), results.count("WARN")
    print(f"\n{len(results) - fails - warns} ok, {warns} warnings, {fails} failures")
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
