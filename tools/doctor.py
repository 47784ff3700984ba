#!/usr/bin/env python3
"""./hil doctor: checks what pea-hil needs from this machine and says what to fix.

  ./hil doctor [--listen-s S [--lcm-url URL] [--channel-prefix P]] [--bridge-config FILE ...]

--listen-s S: instead, listen to the LCM network for S seconds and list the senders
heard on every channel (source_id, signing session, messages, seq range); two
senders at once on <prefix>COMMAND or <prefix>SENSOR fail (a second controller or
plant on the rig, or something replaying a recording).

--bridge-config FILE (repeatable, daq_bridge's --config files in order): instead, check
that rig: its [can] interface exists and is up, its frame mapping resolves (built-in,
[dbc] or [canopen]: daq_bridge --check-config, bus load included) and, for CANopen,
that each node answers SDO with a CiA 401 device type (read only: nothing is written).

Exit status: 0 when nothing fails (warnings allowed), 1 when a check fails."""
import argparse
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


class Lane:
    """One sender's series on a channel: a signing session (source, epoch), or unsigned
    a run of seq counting up (a restart or another sender opens a new one)."""
    MAX_GAP = 4096

    def __init__(self, source, epoch, seq, t):
        self.source, self.epoch, self.first_seq, self.last_seq = source, epoch, seq, seq
        self.first_t = self.last_t = t
        self.messages = 1

    def take(self, seq, t):
        self.last_seq, self.last_t = seq, t
        self.messages += 1


def lane_for(lanes, source, epoch, seq, t):
    same = [ln for ln in lanes if ln.source == source and ln.epoch == epoch]
    if epoch:
        if same:
            if seq > same[0].last_seq:
                same[0].take(seq, t)
            return  # an old seq of a session: a replay or duplicate
    else:
        fits = [ln for ln in same if ln.last_seq < seq <= ln.last_seq + Lane.MAX_GAP]
        if fits:  # the closest continuation, a tie to the most recently active
            min(fits, key=lambda ln: (seq - ln.last_seq, -ln.last_t)).take(seq, t)
            return
    lanes.append(Lane(source, epoch, seq, t))


def listen(args):
    """Lists the senders per channel; FAIL for two at once on COMMAND or SENSOR."""
    import lcm
    try:
        import pea
        signed = {getattr(pea, n)._get_packed_fingerprint() for n in
                  ("command_t", "sensor_t", "param_t", "event_t", "heartbeat_t") if hasattr(pea, n)}
    except ImportError:  # without the types: no signing sessions told apart
        signed = set()
    lc = lcm.LCM(args.lcm_url) if args.lcm_url else lcm.LCM()
    channels = {}

    def on_message(channel, data):
        if len(data) < 28:
            return
        seq, source = int.from_bytes(data[16:24], "big", signed=True), int.from_bytes(data[24:28], "big", signed=True)
        epoch = int.from_bytes(data[-24:-16], "big", signed=True) if data[:8] in signed and len(data) >= 52 else 0
        lane_for(channels.setdefault(channel, []), source, epoch, seq, time.monotonic())

    lc.subscribe(".*", on_message)
    end = time.monotonic() + args.listen_s
    while time.monotonic() < end:
        lc.handle_timeout(max(1, int(1000 * min(0.1, end - time.monotonic()))))
    print(f"pea-hil doctor: senders heard in {args.listen_s:g} s\n")
    if not channels:
        report("WARN", "senders", "nothing heard (is a loop running on this LCM URL?)")
    for channel in sorted(channels):
        lanes = [ln for ln in channels[channel] if ln.messages >= 2] or channels[channel]
        at_once = [(a, b) for i, a in enumerate(lanes) for b in lanes[i + 1:]
                   if a.first_t <= b.last_t and b.first_t <= a.last_t]
        one_only = channel in (args.channel_prefix + "COMMAND", args.channel_prefix + "SENSOR")
        detail = f"{len(lanes)} sender{'s' if len(lanes) != 1 else ''}" + "".join(
            f"\n         source {ln.source}" + (f" session {ln.epoch}" if ln.epoch else " unsigned") +
            f": {ln.messages} messages, seq {ln.first_seq}..{ln.last_seq}" for ln in lanes)
        if one_only and at_once:
            report("FAIL", channel, detail + f"\n         {len(at_once) + 1} of them at once",
                   "one controller and one plant or bridge per rig (channel prefix): stop the other, "
                   "or stop what replays a recording")
        else:
            report("ok", channel, detail)
    fails = results.count("FAIL")
    print(f"\n{len(channels)} channels, {fails} with two senders at once")
    return 1 if fails else 0


def check_bridge(files):
    """The rig of daq_bridge's INI files: interface, mapping, CANopen nodes."""
    import configparser
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    bridge = os.path.join(os.environ.get("PEA_BUILD", os.path.join(root, "build")), "daq_bridge", "daq_bridge")
    cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), strict=False)
    for f in files:
        cp.read(f)
    interface = cp.get("can", "interface", fallback="can0")
    flags = read(f"/sys/class/net/{interface}/flags")
    if flags is None:
        report("FAIL", f"interface {interface}", "does not exist",
               f"ip link set {interface} type can bitrate 1000000 && ip link set {interface} up "
               "(daq_bridge/README.md); or set [can] interface")
    elif not int(flags, 16) & 1:
        report("FAIL", f"interface {interface}", "is down", f"ip link set {interface} up")
    else:
        report("OK", f"interface {interface}", "exists and is up")
    args = [a for f in files for a in ("--config", f)]
    p = subprocess.run([bridge, *args, "--check-config"], capture_output=True, text=True)
    kind = "CANopen" if cp.has_section("canopen") else "DBC" if cp.has_section("dbc") else "built-in"
    detail = (p.stdout + p.stderr).strip().splitlines()
    if p.returncode != 0:
        report("FAIL", f"mapping ({kind})", detail[-1] if detail else f"daq_bridge exit {p.returncode}")
        return
    report("OK", f"mapping ({kind})", detail[-1] if detail else "resolves")
    if kind == "CANopen" and flags is not None:
        script = os.path.join(root, "daq_bridge", "canopen_setup.py")
        p = subprocess.run([sys.executable, script, *args, "--interface", interface, "--probe"],
                           capture_output=True, text=True)
        lines = (p.stdout + p.stderr).strip().splitlines()
        if p.returncode != 0:
            report("FAIL", "CANopen nodes", lines[-1] if lines else f"exit {p.returncode}",
                   "power, wiring, node ids and bit rate of the modules")
        for line in lines:
            if line.startswith("# node "):
                report("OK", "CANopen " + line[2:].split(" answers")[0], "answers SDO:" + line.split(":", 1)[1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--listen-s", type=float, help="listen for S seconds and list the senders per channel")
    ap.add_argument("--lcm-url", default=os.environ.get("LCM_DEFAULT_URL"))
    ap.add_argument("--channel-prefix", default="PEA_")
    ap.add_argument("--bridge-config", action="append", metavar="FILE", help="daq_bridge INI (repeatable): check the rig")
    args = ap.parse_args()
    if args.bridge_config:
        print("pea-hil doctor: the rig of " + ", ".join(args.bridge_config) + "\n")
        check_bridge(args.bridge_config)
        fails, warns = results.count("FAIL"), results.count("WARN")
        print(f"\n{len(results) - fails - warns} ok, {warns} warnings, {fails} failures")
        return 1 if fails else 0
    if args.listen_s is not None:
        if not args.listen_s > 0:
            ap.error("--listen-s: want seconds > 0")
        return listen(args)
    print("pea-hil doctor: this machine, for running the nodes\n")
    for check in (check_multicast, check_ttl, check_rmem, check_can, check_clock, check_realtime,
                  check_stalls):
        check()
    fails, warns = results.count("FAIL"), results.count("WARN")
    print(f"\n{len(results) - fails - warns} ok, {warns} warnings, {fails} failures")
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
