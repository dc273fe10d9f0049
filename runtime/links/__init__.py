"""One link per transport behind one small interface (``Link``): receive, decode to nothing / an IMU
sample / a DVL measurement, send the outputs, send health, close. The vehicle loop has no transport
branches; ``open_link`` picks the implementation by the config's ``source.transport``, importing it
lazily (a CAN-only vehicle never loads pymavlink)."""

from __future__ import annotations

from imuedge.runtime.links.base import Link


def open_link(cfg, health, period_s: float) -> Link:
    """The link ``cfg.source.transport`` names (the config loader has checked the name)."""
    if cfg.source.transport == "can":
        from imuedge.runtime.links.can_link import CanLink

        return CanLink(cfg.source.can, health, period_s, cfg.reconnect_min_s, cfg.reconnect_max_s, cfg.log.can_log)
    from imuedge.runtime.links.mavlink_link import MavlinkLink

    return MavlinkLink(cfg.source.mavlink, health, period_s, cfg.reconnect_min_s, cfg.reconnect_max_s)
