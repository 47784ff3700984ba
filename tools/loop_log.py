"""The one reader of pea-hil event logs (the stock lcm.EventLog and the generated Python
types, package pea), so every tool and test reads a log the same way:

    run = loop_log.read(path)          # prefix "PEA_" by default
    run.y[k], run.t[k]                 # PEA_SENSOR position_m of channel 0, t_s, by sample_index k
    run.r[k]                           # PEA_REFERENCE position_m of channel 0
    run.u[k], run.command[k]           # PEA_COMMAND voltage_V of channel 0, the whole message (enable)
    run.ys[k], run.rs[k], run.us[k]    # the same, every channel: tuples of M, M and N values
    run.status[k], run.truth[k]        # PEA_CONTROLLER_STATUS, PEA_TRUTH messages
    run.n_positions, run.n_voltages    # M and N of the run's samples and commands (None: none)
    run.sensor_recv_us                 # the logger's receive times of PEA_SENSOR, in log order
    run.events                         # PEA_EVENT messages, in log order
    run.acks                           # PEA_PARAM acknowledgements by request_id
    run.common("y", "r")               # sorted sample indices present in each named map

    for ev in loop_log.events(paths):  # every event of one log or of a rotated run's parts
    loop_log.add_accept_torn_argument(ap)  # --accept-torn, for read(..., accept_torn=...)

The checks that close a loop through tools/run_loop.py and judge its log share their
options, their run and their verdict lines:

    loop_log.add_run_arguments(ap)     # --build --run-loop --log --port --config --plant-config
                                       # --duration-s (required unless duration_default) --no-run
    run = loop_log.run_and_read(args)  # run_loop_command(...) unless --no-run, then read(args.log);
                                       # None after "FAIL run_loop" (run_loop.py exited non-zero)
    check = loop_log.Checks()
    check(cond, text)                  # prints "ok   text" or "FAIL text"
    check.ok                           # every check so far passed

A run that lost control or data is a failed run; judge(run) says so (tools/run_loop.py
prints its lines and exits non-zero on a failure):

    v = loop_log.judge(run)            # (read(path, channels=loop_log.JUDGED) is enough)
                                       # v.failures, v.warnings: one-line texts; v.saturation:
                                       # the per-node summary of samples clamped at each bound

Every message of a loop channel reads in one shape, whichever generation wrote it: its
channel fields are lists of its n_positions (M) or n_voltages (N) values (sensor_t.
position_m, command_t.voltage_V, controller_status_t.u_V, plant_truth_t.amplifier_V ...),
a log from before channels (lcmtypes/legacy) giving lists of one, n_* = 1 (as_channels).

A file that is empty or holds no LCM event raises LogError (its message names the file
and what is wrong: tools print it and exit 2, through exit_code). So does a log that
LCM's reader stops in before its end (a killed logger, a copy cut short, an event LCM
rejects such as an empty channel): the events after the tear are lost to every LCM
reader, so a result from the events before it would silently be a result of part of
the run. With accept_torn (a tool's --accept-torn) the events before the tear are used,
after a warning saying where it is. Either is known before the first event is given."""
import collections
import os
import re
import subprocess
import sys

import lcm

# Channel (after the prefix) -> the pea type it carries, for the channels Run keeps.
TYPES = {"SENSOR": "sensor_t", "REFERENCE": "reference_t", "COMMAND": "command_t",
         "CONTROLLER_STATUS": "controller_status_t", "TRUTH": "plant_truth_t", "EVENT": "event_t",
         "PARAM": "param_t", "LOGGER_STATUS": "logger_status_t"}


# The channel fields of each loop type and the count field each is sized by (lcmtypes:
# fixed arrays of PEA_CHANNELS_MAX, the first n of them used).
CHANNEL_FIELDS = {
    "sensor_t": {"position_m": "n_positions"},
    "command_t": {"voltage_V": "n_voltages"},
    "reference_t": {"position_m": "n_positions", "velocity_m_per_s": "n_positions"},
    "plant_truth_t": {"amplifier_V": "n_voltages", "stack_m": "n_voltages", "stack_velocity_m_per_s": "n_voltages",
                      "hysteresis_m": "n_voltages", "position_m": "n_positions"},
    "controller_status_t": {"u_ff_V": "n_voltages", "u_fb_V": "n_voltages", "u_V": "n_voltages",
                            "error_m": "n_positions"},
}


class _Legacy:
    """A message of an older generation, in today's shape (as_channels)."""

    def __init__(self, m, channel_fields):
        for f in m.__slots__:
            v = getattr(m, f)
            setattr(self, f, [v] if f in channel_fields else v)
        for count in set(channel_fields.values()):
            setattr(self, count, 1)
        self.__slots__ = list(m.__slots__) + sorted(set(channel_fields.values()))


def as_channels(m):
    """m with its channel fields as lists of its n values: a decoded message of today's types
    has them trimmed to n (its slots beyond n are 0); one from before channels (one voltage,
    one position) becomes an object of the same fields holding lists of one. Other types: m."""
    channel_fields = CHANNEL_FIELDS.get(type(m).__name__)
    if channel_fields is None:
        return m
    if not hasattr(m, next(iter(channel_fields.values()))):
        return _Legacy(m, channel_fields)
    for f, count in channel_fields.items():
        setattr(m, f, list(getattr(m, f))[:max(0, getattr(m, count))])
    return m


class LogError(RuntimeError):
    """A log that cannot be used; the message is one line naming the file."""


def warn(message):
    print(f"warning: {message}", file=sys.stderr)


def _open(path):
    try:
        return lcm.EventLog(path, "r")
    except OSError as err:
        raise LogError(f"{path}: cannot open: {err.strerror or err}") from None


def check_whole(path, on_warning=warn, accept_torn=False):
    """Reads the log `path` through once: LogError unless it is an LCM event log that
    LCM's reader reads to its end (or, with accept_torn, a warning where it stops);
    the number of events it gives."""
    log = _open(path)
    size, n, end = log.size(), 0, 0
    if size == 0:
        raise LogError(f"{path}: empty file, no events")
    for _ in log:
        n, end = n + 1, log.tell()
    log.close()
    if n == 0:
        raise LogError(f"{path}: not an LCM event log (no event in its {size} bytes)")
    if end != size:
        if not accept_torn:
            raise LogError(f"{path}: torn at byte {end} of {size} (after {n} events): LCM's reader stops there "
                           f"and the rest is unread; --accept-torn to use the {n} events before it")
        on_warning(f"{path}: torn at byte {end} of {size} (after {n} events); using the {n} events before it")
    return n


def events(paths, on_warning=warn, accept_torn=False, on_part=None):
    """An iterator over the events of the logs `paths` (one path or a list, in order),
    each a lcm.Event. Every file is checked (check_whole) here, in the call: a bad one
    raises before anything is read from the iterator. on_part(index, path, counts), when
    given, is called before each file is read (counts: the events of every file)."""
    paths = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    counts = [check_whole(path, on_warning, accept_torn) for path in paths]

    def each():
        for i, (path, n) in enumerate(zip(paths, counts)):
            if on_part:
                on_part(i, path, counts)
            log = _open(path)
            for ev, _ in zip(log, range(n)):
                yield ev
            log.close()
    return each()


def add_accept_torn_argument(ap):
    ap.add_argument("--accept-torn", action="store_true",
                    help="use a log that LCM's reader stops in before its end (killed logger, cut copy, an "
                         "event LCM rejects) up to the tear, with a warning (default: refuse it, exit 2)")


class Run:
    def __init__(self):
        self.y, self.t, self.r, self.u, self.command, self.status, self.truth = {}, {}, {}, {}, {}, {}, {}
        self.ys, self.rs, self.us = {}, {}, {}   # every channel's, tuples
        self.n_positions = self.n_voltages = None
        self.sensor_status, self.logger_status = {}, None  # sensor status bits by k; the logger's last status
        self.logger_status_unsigned = 0   # read with a key: statuses not signed with it (forged), not used
        self.sensor_recv_us, self.events, self.acks = [], [], {}
        self.undecodable = collections.Counter()  # channel -> events that did not decode

    def common(self, *names):
        maps = [getattr(self, n) for n in names]
        return sorted(k for k in maps[0] if all(k in m for m in maps[1:]))

    def add(self, name, m, recv_us):
        """One decoded message of channel prefix + `name`; other types on it are ignored."""
        if TYPES.get(name) != type(m).__name__:
            return
        m = as_channels(m)
        if name == "SENSOR" and m.position_m:
            k = m.sample_index
            self.ys[k], self.t[k], self.n_positions = tuple(m.position_m), m.t_s, m.n_positions
            self.y[k] = m.position_m[0]
            self.sensor_status[k] = m.status
            self.sensor_recv_us.append(recv_us)
        elif name == "REFERENCE" and m.position_m:
            self.rs[m.sample_index] = tuple(m.position_m)
            self.r[m.sample_index] = m.position_m[0]
        elif name == "COMMAND" and m.voltage_V:
            self.us[m.sample_index], self.n_voltages = tuple(m.voltage_V), m.n_voltages
            self.u[m.sample_index], self.command[m.sample_index] = m.voltage_V[0], m
        elif name == "CONTROLLER_STATUS":
            self.status[m.sample_index] = m
        elif name == "TRUTH":
            self.truth[m.sample_index] = m
        elif name == "EVENT":
            self.events.append(m)
        elif name == "PARAM" and m.is_ack:
            self.acks[m.request_id] = m
        elif name == "LOGGER_STATUS":
            self.logger_status = m


# The channels judge() reads: read(..., channels=JUDGED) decodes a third of a run's events.
JUDGED = ("SENSOR", "CONTROLLER_STATUS", "EVENT", "LOGGER_STATUS")


def signed(key, channel, data):
    """Whether an encoded message carries a valid MAC of key (common/pea_auth.h): keyed
    BLAKE2b-128 over the channel, a NUL and every byte before the MAC, its last 16."""
    import hashlib
    import hmac
    mac = hashlib.blake2b(channel.encode() + b"\0" + data[:-16], key=key, digest_size=16).digest()
    return len(data) > 16 and hmac.compare_digest(mac, data[-16:])


def read(paths, prefix="PEA_", on_warning=warn, accept_torn=False, channels=None, key=None):
    """The Run of the logs `paths`; channels: only these (names after the prefix) decoded.
    key (the rig's, 32 bytes): only a logger status signed with it is used (others are
    counted in logger_status_unsigned), as the nodes take only signed messages."""
    import pea
    classes = {name: getattr(pea, type_name) for name, type_name in TYPES.items()
               if channels is None or name in channels}
    # A log written before a type changed: its earlier definitions (lcmtypes/legacy),
    # the newest generation first.
    old = collections.defaultdict(list)
    for package in ("pea_v4", "pea_v2", "pea_v1"):
        try:
            module = __import__(package)
        except ImportError:
            continue
        for name, type_name in TYPES.items():
            if hasattr(module, type_name):
                old[name].append(getattr(module, type_name))
    run = Run()
    for ev in events(paths, on_warning, accept_torn):
        name = ev.channel[len(prefix):] if ev.channel.startswith(prefix) else None
        if name == "LOGGER_STATUS" and key is not None and name in classes and not signed(key, ev.channel, ev.data):
            run.logger_status_unsigned += 1
            continue
        if name in classes:
            m = None
            for cls in (classes[name], *old[name]):
                try:
                    m = cls.decode(ev.data)
                except Exception:  # noqa: BLE001  (a corrupt payload: counted, reported below)
                    continue
                break
            if m is None:
                run.undecodable[ev.channel] += 1
                continue
            run.add(name, m, ev.timestamp)
    for channel, n in sorted(run.undecodable.items()):
        on_warning(f"{n} events on {channel} do not decode; skipped")
    return run


# Sensor status bits (plant_sim/plant_node.h) and the failed-run rule's shares.
STATUS_LATE, STATUS_COMMAND_TIMEOUT = 2, 4
SATURATION_WARN_SHARE = 0.01   # commands at one bound: a warning above this share of samples
SATURATION_FAIL_SHARE = 0.10   # ... and a failed run above this one ("far beyond its share")
_SATURATION = re.compile(r"(\d+) of (\d+) samples clamped: (\d+) at the lower bound \(([^)]*)\), "
                         r"(\d+) at the upper bound \(([^)]*)\)")


class Verdict:
    def __init__(self):
        self.failures, self.warnings, self.saturation = [], [], []

    @property
    def failed(self):
        return bool(self.failures)


def _count(n):
    return f"{n:,}"


def judge(run, saturation_fail_share=SATURATION_FAIL_SHARE, accept_loss=False):
    """What `run` (a Run) lost, counted from its samples, not from the nodes' own claims:
    failures (samples in fault, in command timeout, missing from the log, a fatal event, no
    run_complete, commands at one bound beyond saturation_fail_share of the samples) and
    warnings (late samples, saturation above SATURATION_WARN_SHARE). accept_loss: messages
    lost on the way (missing samples, the logger's counts) are warnings, for a run on a
    network made lossy on purpose; lost control still fails."""
    v = Verdict()
    for e in run.events:
        if e.severity >= 3:
            v.failures.append(f"{e.node}: {e.code}: {e.text}")
    if not any(e.node == "plant_sim" and e.code == "run_complete" for e in run.events):
        v.failures.append("plant_sim never reported run_complete")
    # The controller's status says what it sent: mode 0 (idle) is enable = 0, the safe voltage.
    fault = sorted(k for k, st in run.status.items() if st.fault or st.mode == 0)
    if fault:
        v.failures.append(f"{_count(len(fault))} samples answered in fault (enable = 0, the safe voltage; "
                          f"first at sample {fault[0]})")
    timed_out = [k for k, st in run.sensor_status.items() if st & STATUS_COMMAND_TIMEOUT]
    if timed_out:
        actions = {"0 V" if "0 V" in e.text else "held" for e in run.events if e.code == "command_timeout"}
        v.failures.append(f"{_count(len(timed_out))} samples in command timeout (the plant "
                          f"{' or '.join(sorted(actions)) or 'at 0 V or held'}; first at sample {min(timed_out)})")
    late = sum(1 for st in run.sensor_status.values() if st & STATUS_LATE)
    if late:
        v.warnings.append(f"{_count(late)} late samples (the previous command held one period each)")
    if run.y:
        last = max(run.y)
        missing = last + 1 - len(run.y)
        if missing:
            (v.warnings if accept_loss else v.failures).append(
                f"{_count(missing)} of {_count(last + 1)} sensor samples missing from the log")
    if run.logger_status_unsigned:
        v.failures.append(f"{_count(run.logger_status_unsigned)} logger statuses in the log are not signed with the "
                          f"rig's key (forged on the rig, or another logger): judged by the signed one only"
                          + ("" if run.logger_status is not None else ", and there is none"))
    st = run.logger_status
    if st is not None:
        dropped = st.queue_dropped + st.too_large_dropped + st.write_lost
        gaps = sum(st.gaps)
        if dropped or gaps:
            (v.warnings if accept_loss else v.failures).append(f"the logger lost {_count(dropped)} messages and counted {_count(gaps)} missing "
                              f"on the network")
    for e in run.events:
        m = _SATURATION.search(e.text) if e.code == "saturation" else None
        if not m:
            continue
        n, low, high = int(m[2]), int(m[3]), int(m[5])
        v.saturation.append(f"{e.node} {low:,} at the lower bound ({m[4]}), {high:,} at the upper ({m[6]}) "
                            f"of {n:,}")
        share = max(low, high) / n if n else 0.0
        text = (f"{e.node}: {100 * share:.1f} % of the samples clamped at one bound "
                f"({low:,} at {m[4]}, {high:,} at {m[6]} of {n:,}): the reference may be beyond what the "
                f"actuator reaches (or below its remanence), or a feedforward model disagrees with the plant")
        if share > saturation_fail_share:
            v.failures.append(text)
        elif share > SATURATION_WARN_SHARE:
            v.warnings.append(text)
    return v


def exit_code(main, argv=None):
    """main(argv)'s exit code; a LogError becomes its one-line message and exit code 2."""
    try:
        return main(argv)
    except LogError as err:
        print(f"{os.path.splitext(os.path.basename(sys.argv[0]))[0]}: {err}", file=sys.stderr)
        return 2


def run_loop_command(run_loop, build, log, port, duration_s, configs=(), plant_configs=(), extra=()):
    """The tools/run_loop.py command line of the tests: lockstep on udpm port `port`."""
    cmd = [sys.executable, run_loop, "--build", build, "--log", log, "--duration-s", str(duration_s),
           "--lcm-url", f"udpm://239.255.76.67:{port}?ttl=0", "--quiet", "--timeout-s", "120"]
    cmd += [a for c in configs for a in ("--config", c)]
    cmd += [a for c in plant_configs for a in ("--plant-config", c)]
    return cmd + list(extra)


def add_run_arguments(ap, duration_default=None):
    """The options of a check that closes one loop with run_and_read; --run-loop defaults to
    the tools/run_loop.py beside this file, --duration-s is required when no default is given."""
    ap.add_argument("--build", required=True)
    ap.add_argument("--run-loop", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "run_loop.py"))
    ap.add_argument("--log", required=True)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--config", action="append", default=[])
    ap.add_argument("--plant-config", action="append", default=[])
    ap.add_argument("--duration-s", type=float, default=duration_default, required=duration_default is None)
    ap.add_argument("--no-run", action="store_true", help="only check an existing log")


def run_and_read(args, extra=()):
    """The Run of args.log, after closing the loop that add_run_arguments' options describe
    (not with --no-run); None, after printing "FAIL run_loop", when run_loop.py exits non-zero."""
    if not args.no_run:
        cmd = run_loop_command(args.run_loop, args.build, args.log, args.port, args.duration_s,
                               args.config, args.plant_config, extra)
        if subprocess.run(cmd).returncode != 0:
            print("FAIL run_loop")
            return None
    return read(args.log)


class Checks:
    """check(cond, text) prints "ok   text" or "FAIL text"; check.ok: every check so far passed."""

    def __init__(self):
        self.ok = True

    def __call__(self, cond, text):
        self.ok &= bool(cond)
        print(("ok   " if cond else "FAIL ") + text)
