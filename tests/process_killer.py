"""Kill one process mid-run from a side thread: the tests of a worker that dies while it runs a task."""

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path


def process_ids(matches: Callable[[int, bytes], bool]) -> list[int]:
    """The live processes whose (parent id, command line) ``matches`` accepts."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parent = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            if matches(parent, (stat.parent / "cmdline").read_bytes()):
                pids.append(int(stat.parent.name))
        except (OSError, ValueError, IndexError):
            continue  # ended while being read
    return pids


@contextlib.contextmanager
def killing_one(find: Callable[[], list[int]], ready: Callable[[], bool] = lambda: True, settle_s: float = 0.0,
                timeout_s: float = 120.0):
    """While the block runs: once ``ready()`` and ``find()`` names a process, wait ``settle_s`` and SIGKILL the
    first one named. Yields the list of killed pids (one, or none if nothing was found in time)."""
    killed: list[int] = []
    done = threading.Event()

    def kill_once():
        deadline = time.monotonic() + timeout_s
        while not done.is_set() and time.monotonic() < deadline:
            if ready() and (pids := find()):
                time.sleep(settle_s)
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_once)
    killer.start()
    try:
        yield killed
    finally:
        done.set()
        killer.join()
