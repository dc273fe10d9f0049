"""The python-can interfaces imuedge opens: those that reach a CAN bus attached to this computer (a SocketCAN
device, a USB or PCI adapter, a serial line) or stay inside one process (``virtual``). python-can's interfaces
that carry frames over an IP network are not on the list: a vehicle's frames have no business leaving the
vehicle, and on shared machines such packets leave the host. Tests use ``virtual`` in one process, and slcan
or MAVLink over a pty between processes. One list for every command that opens a bus (the runtime's config,
``imuedge sim stream``), checked before anything is opened."""

from __future__ import annotations

from imuedge.core.errors import ConfigError

LOCAL_CAN_INTERFACES = frozenset({
    "socketcan", "slcan", "serial", "virtual",  # Linux's own, a serial USB-CAN adapter, a serial line, in-process
    "canalystii", "cantact", "etas", "gs_usb", "iscan", "ixxat", "kvaser", "neousys", "neovi", "nican", "nixnet",
    "pcan", "robotell", "seeedstudio", "systec", "usb2can", "vector",  # vendors' USB / PCI adapters and drivers
})


def check_can_interface(name: str, key: str = "interface") -> None:
    """A ConfigError naming ``key`` unless ``name`` is an interface to a bus on this computer."""
    if name not in LOCAL_CAN_INTERFACES:
        raise ConfigError(f"{key}: {name!r} is not a python-can interface to a CAN bus on this computer; "
                          f"imuedge opens one of {sorted(LOCAL_CAN_INTERFACES)}")
