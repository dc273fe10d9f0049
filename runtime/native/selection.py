"""Which per-sample path a run takes: ``sample_path: auto | native | python`` in the runtime config.

``auto`` takes the compiled path where it covers the source (CAN over slcan with the fast host class, the project's
frames or J1939's, with or without a CAN log; MAVLink on a serial device, not a URL port) and the library loads; anything else
runs the pure-Python path, and the run's summary says why.
``native`` where it cannot run is a config error at start, naming the reason; ``python`` is the reference path.
"""

from __future__ import annotations

import logging

from imuedge.core.errors import ConfigError
from imuedge.runtime.native.library import load_library

log = logging.getLogger("imuedge.runtime")


def native_not_covering(cfg) -> str | None:
    """Why the compiled path does not cover this config's source, or None where it does."""
    if cfg.source.transport == "mavlink":
        device = cfg.source.mavlink.device
        return f"source.mavlink.device {device}: a URL port has no descriptor for the compiled path" if "://" in device else None
    can = cfg.source.can
    if can.interface != "slcan" or not can.options.get("fast", True):
        return f"interface {can.interface}{' with fast: false' if can.interface == 'slcan' else ''}: the compiled path reads slcan"
    return None


def choose_sample_path(cfg):
    """(the loaded library or None, "native" | "python", why)."""
    wanted = cfg.sample_path
    if wanted == "python":
        return None, "python", "sample_path: python"
    reason = native_not_covering(cfg)
    if reason is None:
        library, where = load_library()
        if library is not None:
            return library, "native", f"compiled ({where})"
        reason = where
    if wanted == "native":
        raise ConfigError(f"sample_path: native cannot run: {reason}")
    log.info("per-sample path: pure Python (%s)", reason)
    return None, "python", reason
