"""What ``imuedge sim stream`` plays on: the sequence (simulated from a preset and a seed) and the port the node
speaks on (a pty it owns as the USB-CAN adapter or the flight controller, a real serial port, or a python-can bus),
each made ready the way the hardware would be — the adapter waits for the host to open the channel, the flight
controller for the runtime's first HEARTBEAT."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from imuedge.core.errors import TransportError
from imuedge.core.recording import Recording
from imuedge.firmware_sim.stream import CanSink, MavlinkSink


def simulated_sequence(preset: str, minutes: float, seed: int) -> Recording:
    """A fresh sequence of ``preset``: one sensor unit (and reference unit) drawn from ``seed``, then its motion."""
    from imuedge.firmware_sim.generate import simulate_sequence
    from imuedge.firmware_sim.imu_error_model import draw_unit
    from imuedge.firmware_sim.scenarios import scenario

    sc = scenario(preset)
    unit_seed, ref_seed, seq_seed = np.random.SeedSequence(seed).spawn(3)
    unit = draw_unit(sc.imu(), np.random.default_rng(unit_seed))
    reference = draw_unit(sc.reference_imu(), np.random.default_rng(ref_seed)) if sc.reference_imu else None
    return simulate_sequence(sc, minutes, seq_seed, unit, reference, f"{preset}_stream")


def check_node_port(transport: str, interface: str) -> None:
    """Before anything is simulated or opened: a python-can bus must be one on this computer (ConfigError)."""
    if transport != "serial" and interface != "slcan-pty":
        from imuedge.core.protocol.can_interfaces import check_can_interface

        check_can_interface(interface, "--interface")


def open_node_port(transport: str, interface: str, channel: str, link: str, device: str | None, baud: int,
                   protocol: str, wait_s: float, say: Callable[[str], None]):
    """(sink, port) for the node, ready to stream; TransportError when nobody came within ``wait_s``."""
    check_node_port(transport, interface)
    if transport == "serial":
        if device:
            import serial

            port = serial.serial_for_url(device, baudrate=baud)
            return MavlinkSink(port), port
        from imuedge.firmware_sim.pty_link import PtyLink

        port = PtyLink(link)
        say(f"MAVLink node on {port.slave_name} (link {link}); waiting for the runtime's HEARTBEAT")
        if not _wait_for_bytes(port, wait_s):
            port.close()
            raise TransportError(f"nothing heard on {link} within {wait_s} s")
        return MavlinkSink(port), port
    if interface == "slcan-pty":
        from imuedge.firmware_sim.slcan_adapter import SlcanAdapter

        port = SlcanAdapter(link)
        say(f"slcan adapter on {port.link.slave_name} (link {link}); waiting for the host to open it")
        if not port.wait_open(wait_s):
            port.close()
            raise TransportError(f"nobody opened {link} within {wait_s} s")
        return CanSink(port, protocol), port
    import can

    port = can.Bus(interface=interface, channel=channel)
    return CanSink(port, protocol), port


def close_node_port(port) -> None:
    (port.shutdown if hasattr(port, "shutdown") else port.close)()


def _wait_for_bytes(link, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if link.read_available():
            return True
        time.sleep(0.01)
    return False
