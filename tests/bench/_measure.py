"""Timing and peak memory the way asbuilt-bench measures its own jobs (same process protocol)."""
import json
import sys
import time


def status_bytes(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key):
                return int(line.split()[1]) * 1024
    return 0


def reset_hwm():
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def timed(fn):
    """Runs fn(); returns (result, {seconds, rss_before, hwm_after, hwm_reset})."""
    reset = reset_hwm()
    rss0 = status_bytes("VmRSS:")
    t = time.perf_counter()
    r = fn()
    dt = time.perf_counter() - t
    return r, {"seconds": dt, "rss_before": rss0, "hwm_after": status_bytes("VmHWM:"), "hwm_reset": reset}


def emit(d):
    sys.stdout.write(json.dumps(d) + "\n")
    sys.stdout.flush()
