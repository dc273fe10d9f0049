"""Memory figures of a process from Linux's /proc/PID/status (None where there is no /proc)."""

from __future__ import annotations

from pathlib import Path


def proc_status_mb(field: str, pid: int | str = "self") -> float | None:
    """``field`` of /proc/PID/status in MB: VmRSS (resident now), VmHWM (peak resident since exec; ru_maxrss
    would include the parent's before a fork)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(f"{field}:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None
