"""One link per transport behind one small interface (``Link``): receive, decode to nothing / an IMU
sample / a DVL measurement, send the outputs, send health, close. The vehicle loop has no transport
branches; ``open_link`` picks the implementation by the config's ``source.transport``, importing it
lazily (a CAN-only vehicle never loads pymavlink)."""

from __future__ import annotations

from imuedge.runtime.links.base import Link


def open_link(cfg, health, period_s: float, sample_path: tuple | None = None) -> Link:
    """The link ``cfg.source.transport`` names (the config loader has checked the name); over slcan and MAVLink with
    the compiled per-sample path where ``sample_path`` and the library allow (``link.sample_path`` says which ran).
    ``sample_path``: ``choose_sample_path(cfg)`` made already (the loop's estimator takes the same)."""
    from imuedge.runtime.native.selection import choose_sample_path

    library, used, reason = sample_path or choose_sample_path(cfg)
    if cfg.source.transport == "can":
        if library is not None:
            from imuedge.runtime.links.native_slcan_link import NativeSlcanLink

            link = NativeSlcanLink(cfg.source.can, health, period_s, cfg.reconnect_min_s, cfg.reconnect_max_s, library,
                                   cfg.log.can_log)
        else:
            from imuedge.runtime.links.can_link import CanLink

            link = CanLink(cfg.source.can, health, period_s, cfg.reconnect_min_s, cfg.reconnect_max_s, cfg.log.can_log)
    elif library is not None:
        from imuedge.runtime.links.native_mavlink_link import NativeMavlinkLink

        link = NativeMavlinkLink(cfg.source.mavlink, health, period_s, cfg.reconnect_min_s, cfg.reconnect_max_s, library)
    else:
        from imuedge.runtime.links.mavlink_link import MavlinkLink

        link = MavlinkLink(cfg.source.mavlink, health, period_s, cfg.reconnect_min_s, cfg.reconnect_max_s)
    link.sample_path = {"used": used, "why": reason}
    return link
