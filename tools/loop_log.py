"""Reads a logged closed-loop run (the stock lcm.EventLog and the generated Python
types, package pea) into the messages of each sample, keyed by sample_index:

    run = loop_log.read(path)          # prefix "PEA_" by default
    run.y[k], run.t[k]                 # PEA_SENSOR position_m, t_s
    run.r[k]                           # PEA_REFERENCE position_m
    run.u[k]                           # PEA_COMMAND voltage_V
    run.status[k], run.truth[k]        # PEA_CONTROLLER_STATUS, PEA_TRUTH messages
    run.events                         # PEA_EVENT messages, in log order
    run.acks                           # PEA_PARAM acknowledgements by request_id
    run.common("y", "r")               # sorted sample indices present in each named map

Used by the tools and the tests that judge a run, so each reads a log the same way."""
import lcm


class Run:
    def __init__(self):
        self.y, self.t, self.r, self.u, self.status, self.truth = {}, {}, {}, {}, {}, {}
        self.events, self.acks = [], {}

    def common(self, *names):
        maps = [getattr(self, n) for n in names]
        return sorted(k for k in maps[0] if all(k in m for m in maps[1:]))


def read(path, prefix="PEA_"):
    import pea
    run = Run()
    for ev in lcm.EventLog(path, "r"):
        ch = ev.channel[len(prefix):] if ev.channel.startswith(prefix) else None
        if ch == "SENSOR":
            m = pea.sensor_t.decode(ev.data)
            run.y[m.sample_index], run.t[m.sample_index] = m.position_m, m.t_s
        elif ch == "REFERENCE":
            m = pea.reference_t.decode(ev.data)
            run.r[m.sample_index] = m.position_m
        elif ch == "COMMAND":
            m = pea.command_t.decode(ev.data)
            run.u[m.sample_index] = m.voltage_V
        elif ch == "CONTROLLER_STATUS":
            m = pea.controller_status_t.decode(ev.data)
            run.status[m.sample_index] = m
        elif ch == "TRUTH":
            m = pea.plant_truth_t.decode(ev.data)
            run.truth[m.sample_index] = m
        elif ch == "EVENT":
            run.events.append(pea.event_t.decode(ev.data))
        elif ch == "PARAM":
            m = pea.param_t.decode(ev.data)
            if m.is_ack:
                run.acks[m.request_id] = m
    return run


def run_loop_command(run_loop, build, log, port, duration_s, configs=(), plant_configs=(), extra=()):
    """The tools/run_loop.py command line of the tests: lockstep on udpm port `port`."""
    import sys
    cmd = [sys.executable, run_loop, "--build", build, "--log", log, "--duration-s", str(duration_s),
           "--lcm-url", f"udpm://239.255.76.67:{port}?ttl=0", "--quiet", "--timeout-s", "120"]
    cmd += [a for c in configs for a in ("--config", c)]
    cmd += [a for c in plant_configs for a in ("--plant-config", c)]
    return cmd + list(extra)
