"""What the CANopen vcan scenarios (vcan_canopen.py, device_loop.py) share."""
import signal
import subprocess


def stop(p, sig=signal.SIGTERM, timeout_s=60):
    """Sends sig to a process still running, waits up to timeout_s (then kills it); its exit code."""
    if p.poll() is None:
        p.send_signal(sig)
        try:
            p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
    return p.returncode
