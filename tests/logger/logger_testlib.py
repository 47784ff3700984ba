"""Shared by the logger's integration tests: start the logger node, publish pea
messages with known seq and timestamps over real udpm, and read logs back with the
stock Python lcm.EventLog (independently of the C code)."""
import os
import signal
import struct
import subprocess
import time

import lcm

EVENT_HEADER_BYTES = 28  # LCM framing: sync word, eventnum, timestamp, two lengths


def url(port):
    return f"udpm://239.255.76.67:{port}?ttl=0"


class Logger:
    """The logger node as a child process; stderr kept for the checks."""

    def __init__(self, build, output, port, *extra, source_id=None):
        cmd = [f"{build}/logger/logger", "-o", output, "--lcm-url", url(port), *extra]
        if source_id is not None:
            cmd += ["--source-id", str(source_id)]
        self.proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
        self.stderr = ""

    def wait_ready(self, lc, timeout_s=5.0):
        """Until the logger's READY heartbeat is heard on lc (an lcm.LCM)."""
        import pea
        ready = []
        sub = lc.subscribe("PEA_HEARTBEAT", lambda ch, data: ready.append(pea.heartbeat_t.decode(data)))
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not any(h.node == "logger" and h.state >= 1 for h in ready):
            lc.handle_timeout(50)
            if self.proc.poll() is not None:
                break
        lc.unsubscribe(sub)
        return any(h.node == "logger" and h.state >= 1 for h in ready)

    def wait(self, timeout_s=20):
        """Until the logger exits by itself (no signal sent); its exit status."""
        try:
            _, self.stderr = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, self.stderr = self.proc.communicate()
        return self.proc.returncode

    def stop(self, sig=signal.SIGTERM, timeout_s=20):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.wait(timeout_s)


def fresh_log(folder, name):
    """folder/name, the folder made and an old file of that name removed."""
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, name)
    if os.path.exists(path):
        os.remove(path)
    return path


def raw_sender(port):
    """Sends raw bytes as one udpm datagram to the group of url(port): send(data)."""
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
    return lambda data: s.sendto(data, ("239.255.76.67", port))


def sensor(seq, source_id, utime, k=None, position_m=0.0):
    import pea
    m = pea.sensor_t()
    m.utime, m.seq, m.source_id = utime, seq, source_id
    m.sample_index = seq if k is None else k
    m.t_s = m.sample_index * 1e-4
    m.n_positions, m.position_m[0] = 1, position_m
    return m


def read_events(path):
    """Every event of a log, and the bytes of the file they account for. The
    reader stops at a torn tail; torn = file size - accounted bytes."""
    events = list(lcm.EventLog(path, "r"))
    accounted = sum(EVENT_HEADER_BYTES + len(ev.channel) + len(ev.data) for ev in events)
    return events, accounted, os.path.getsize(path) - accounted


def logplayer_count(logplayer, path, port):
    """Events lcm-logplayer plays from a log (its -v lists one line per event)."""
    out = subprocess.run([logplayer, "-v", "-s", "1000", "-l", url(port), path],
                         capture_output=True, text=True, timeout=60)
    return out.returncode, sum(1 for line in out.stdout.splitlines() if " Channel " in line)


def seq_of(data):
    """seq and source_id of an encoded pea message (after fingerprint and utime)."""
    return struct.unpack(">qi", data[16:28])


def last_status(events, source_id=4, channel="PEA_LOGGER_STATUS"):
    import pea
    st = [pea.logger_status_t.decode(ev.data) for ev in events if ev.channel == channel]
    st = [s for s in st if s.source_id == source_id]
    return st[-1] if st else None


class Checks:
    def __init__(self):
        self.failures = 0

    def __call__(self, ok, text):
        print(("ok   " if ok else "FAIL ") + text, flush=True)
        self.failures += not ok

    def result(self):
        print("all checks passed" if not self.failures else f"{self.failures} failed")
        return 1 if self.failures else 0


# ---- rotation and stop signals (check_rotation.py, check_stop_drain.py) ----------

class Publisher:
    """PEA_SENSOR from one source with seq 0, 1, 2, ..., paced at rate_hz in bursts
    (Python reaches the rate that way). sent = messages lc.publish took; a publish
    that raised is not counted as sent (its seq is in failed)."""

    def __init__(self, lc, rate_hz, source_id=1, channel="PEA_SENSOR", burst=50):
        self.lc, self.rate_hz, self.source_id, self.channel, self.burst = lc, rate_hz, source_id, channel, burst
        self.seq = 0
        self.sent = 0
        self.failed = []
        self.t0 = None

    def _publish_one(self):
        try:
            self.lc.publish(self.channel, sensor(self.seq, self.source_id, int(time.time() * 1e6)).encode())
            self.sent += 1
        except OSError:
            self.failed.append(self.seq)
        self.seq += 1

    def run(self, duration_s, between=None):
        """Publishes for duration_s from the first call on (the pace continues across
        calls). between(self), called after every burst, may return True to stop."""
        if self.t0 is None:
            self.t0 = time.monotonic()
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            for _ in range(self.burst):
                self._publish_one()
            if between is not None and between(self):
                return
            delay = self.t0 + self.seq / self.rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def flood(self, count):
        """count messages as fast as Python sends them (a backlog for the logger); the
        pace of run() then goes on from here, without a pause to make up for it."""
        if self.t0 is None:
            self.t0 = time.monotonic()
        begin = time.monotonic()
        for _ in range(count):
            self._publish_one()
        self.t0 += (time.monotonic() - begin) - count / self.rate_hz

    def sent_seqs(self):
        failed = set(self.failed)
        return [s for s in range(self.seq) if s not in failed]


def udp_drops(pid):
    """Datagrams the kernel dropped on pid's UDP sockets since they were opened (full
    receive buffer): the drops column of /proc/PID/net/udp and udp6 for the socket
    inodes among its file descriptors, summed. None when it cannot be read (the
    process has exited)."""
    try:
        inodes = set()
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                inodes.add(link[len("socket:["):-1])
        total = 0
        for table in ("udp", "udp6"):
            with open(f"/proc/{pid}/net/{table}") as f:
                for line in f.readlines()[1:]:
                    fields = line.split()
                    if len(fields) >= 13 and fields[9] in inodes:
                        total += int(fields[12])
        return total
    except OSError:
        return None


def metadata(event):
    """The key=value lines of a LOG_METADATA event, as a dict (and the event itself)."""
    import pea
    ev = pea.event_t.decode(event.data)
    return dict(line.split("=", 1) for line in ev.text.splitlines() if "=" in line), ev


SUMMARY_RE = (r"logger: (\d+) events, (\d+) payload bytes in (\d+) file\(s\), last (\S+); (\d+) messages "
              r"missing \(seq gaps\) in (\d+) streams; (\d+) dropped by the logger")


def summary(stderr):
    """The logger's last stderr line as (events, payload bytes, files, last file,
    seq gaps, streams, dropped), or None."""
    import re
    found = re.findall(SUMMARY_RE, stderr)
    if not found:
        return None
    e, b, n, last, gaps, streams, dropped = found[-1]
    return int(e), int(b), int(n), last, int(gaps), int(streams), int(dropped)


def seqs_by_stream(events):
    """(channel, source_id) -> [seq, ...] in log order, for every pea message."""
    out = {}
    for ev in events:
        if len(ev.data) >= 28 and ev.channel != "PEA_LOG_METADATA":
            seq, src = seq_of(ev.data)
            out.setdefault((ev.channel, src), []).append(seq)
    return out
