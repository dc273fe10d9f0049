"""A live session as on the vehicle, on one machine: the firmware node in its own process plays the USB-CAN
adapter (slcan) or the flight controller (MAVLink 2) on a pseudo-terminal, ``imuedge run`` in another process reads
it in real time. Shared by ``imuedge demo`` and ``imuedge bench``."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from imuedge.core.errors import TransportError
from imuedge.core.proc_status import proc_status_mb
from imuedge.core.progress import Progress
from imuedge.core.python_command import python_module

SLCAN_OPTIONS = {"sleep_after_open": 0, "tty_baudrate": 3000000}
MAVLINK_BAUD = 921600  # a flight controller's companion port at 500 Hz HIGHRES_IMU (a pty passes bytes at any rate)


def _pinned(core: int | None):
    if core is None or not hasattr(os, "sched_setaffinity") or core >= os.cpu_count():
        return None
    return lambda: os.sched_setaffinity(0, {core})


def _wait_sampling_rss(proc: subprocess.Popen, every_s: float, until: subprocess.Popen | None = None,
                       progress: Progress | None = None) -> list[tuple[float, float]]:
    """Wait for ``until`` (default ``proc``) to end, sampling ``proc``'s resident set every ``every_s``:
    [(seconds since start, MB)]; ``progress`` told the seconds gone."""
    started, samples = time.monotonic(), []
    until = until or proc
    while until.poll() is None and proc.poll() is None:
        rss = proc_status_mb("VmRSS", proc.pid)
        if rss is not None:
            samples.append((time.monotonic() - started, rss))
        if progress is not None:
            progress.at(round(min(time.monotonic() - started, progress.total)))
        time.sleep(every_s)
    return samples


def stream_into_runtime(model_dir: Path, node_source: list[str], work: Path, name: str, log: dict | None = None,
                        node_core: int | None = None, runtime_core: int | None = None, node_faults: str | None = None,
                        rss_every_s: float | None = None, sigkill_after_node: bool = False,
                        realtime: dict | None = None, loop_argv: list[str] | None = None,
                        sample_path: str | None = None, expected_s: float | None = None,
                        transport: str = "can") -> dict[str, Any]:
    """``node_source``: ``["--replay", FILE]`` or ``["--preset", "auv", "--minutes", "10"]``. Returns the runtime's
    summary, the node's stats, the runtime's log lines and its CPU from start-up on; with ``rss_every_s`` also
    the runtime's resident set sampled that often (``rss_mb``: [(s, MB)]). ``sigkill_after_node``: once the node
    has sent its last sample the runtime is killed with SIGKILL instead of left to exit (no summary then:
    ``runtime`` is None; what it left on disk is the test). ``loop_argv``: another loop than ``imuedge run`` reads
    the node (its arguments after the interpreter, ``{link}`` replaced by the pty's path; it prints a JSON summary).
    ``sample_path``: the runtime config's (default its own, auto). ``expected_s``: how long the stream should take,
    for a progress line on stderr every few seconds. ``transport``: ``can`` (slcan, the project's frames), ``j1939``
    (slcan, J1939 ARI + ACCS) or ``mavlink``."""
    over_slcan = transport in ("can", "j1939")
    link = work / f"{'slcan' if over_slcan else 'mavlink'}_{name}"
    config = work / f"runtime_{name}.yaml"
    protocol = "j1939" if transport == "j1939" else "imuedge"
    source = ({"transport": "can", "can": {"interface": "slcan", "channel": str(link), "options": SLCAN_OPTIONS,
                                           "protocol": protocol}}
              if over_slcan else {"transport": "mavlink", "mavlink": {"device": str(link), "baud": MAVLINK_BAUD}})
    node_port = (["--interface", "slcan-pty", "--protocol", protocol] if over_slcan
                 else ["--transport", "serial", "--baud", str(MAVLINK_BAUD)])
    config.write_text(json.dumps({
        "model": str(model_dir), "source": source,
        "log": log or {}, "stop": {"idle_exit_s": 3.0}, **({"realtime": realtime} if realtime else {}),
        **({"sample_path": sample_path} if sample_path else {})}, indent=1))
    node = subprocess.Popen([*python_module("imuedge.cli"), "sim", "stream", *node_source, *node_port, "--link", str(link),
                             "--speed", "1", "--linger-s", "1",
                             *(["--faults", node_faults] if node_faults else [])],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_pinned(node_core))
    deadline = time.monotonic() + 120
    while not link.exists() and time.monotonic() < deadline and node.poll() is None:
        time.sleep(0.05)
    before, started = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic()
    argv = ([sys.executable, *(a.replace("{link}", str(link)) for a in loop_argv)] if loop_argv
            else [*python_module("imuedge.cli"), "run", "--config", str(config), "--json"])
    runtime = subprocess.Popen(argv, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, preexec_fn=_pinned(runtime_core))
    # the runtime's log is sparse (each fault kind at its 1st, 10th, 100th …), so the pipes cannot fill meanwhile
    until = node if sigkill_after_node else runtime
    progress = Progress(f"streaming {name} into imuedge run", expected_s, " s") if expected_s else None
    rss_mb = (_wait_sampling_rss(runtime, rss_every_s or 1.0, until, progress)
              if rss_every_s or sigkill_after_node or progress else [])
    if progress is not None and not rss_every_s:
        rss_mb = []  # sampled only to wait: not asked for
    killed = sigkill_after_node and runtime.poll() is None
    if killed:
        runtime.send_signal(signal.SIGKILL)
    output, log_lines = runtime.communicate()  # reaps the runtime only: the node is still running or unreaped
    after, wall_s = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic() - started
    node_out, node_err = node.communicate(timeout=60)
    if node.returncode != 0:  # a rehearsal whose node died is not a pass, whatever the runtime counted
        raise TransportError(f"the simulated node (imuedge sim stream) failed with exit {node.returncode}: "
                             f"{(node_err.strip().splitlines() or ['no message'])[-1]}")
    if runtime.returncode != 0 and not killed:
        raise RuntimeError(f"imuedge run failed:\n{log_lines[-2000:]}")
    cpu_s = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"runtime": None if killed else json.loads(output), "killed": killed,
            "node": json.loads(node_out.strip().splitlines()[-1]), "runtime_log": log_lines,
            "cpu_percent_including_startup": 100.0 * cpu_s / wall_s, "rss_mb": rss_mb}
