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

    def stop(self, sig=signal.SIGTERM, timeout_s=20):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            _, self.stderr = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, self.stderr = self.proc.communicate()
        return self.proc.returncode


def sensor(seq, source_id, utime, k=None, position_m=0.0):
    import pea
    m = pea.sensor_t()
    m.utime, m.seq, m.source_id = utime, seq, source_id
    m.sample_index = seq if k is None else k
    m.t_s = m.sample_index * 1e-4
    m.position_m = position_m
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
