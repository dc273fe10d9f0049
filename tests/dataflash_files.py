"""ArduPilot DataFlash (.bin) files made to the format ArduPilot writes (AP_Logger: each message 0xA3 0x95, its type
byte, then its fields packed little endian; FMT messages (type 128: Type, Length, Name[4], Format[16], Columns[64])
define the others). No Python writer exists; every test reads the fixture back through pymavlink's DFReader first."""

from __future__ import annotations

import struct
from pathlib import Path

_STRUCT = {"Q": "Q", "B": "B", "f": "f", "I": "I", "N": "16s"}
HEAD = b"\xa3\x95"


def _fmt_message(type_id: int, name: str, fmt: str, columns: str) -> bytes:
    length = 3 + struct.calcsize("<" + "".join(_STRUCT[c] for c in fmt))
    return HEAD + struct.pack("<BBB4s16s64s", 128, type_id, length, name.encode(), fmt.encode(), columns.encode())


def write_dataflash(path: Path, messages: dict[str, tuple[str, str, list[tuple]]]) -> Path:
    """``messages``: name → (format chars, columns, rows); rows are merged in TimeUS (first field) order."""
    out = bytearray()  # FMT itself (type 128) is known to every reader: not defined in the file
    types = {name: 129 + i for i, name in enumerate(messages)}
    for name, (fmt, columns, _) in messages.items():
        out += _fmt_message(types[name], name, fmt, columns)
    rows = [(row[0], name, row) for name, (_, _, rs) in messages.items() for row in rs]
    for _, name, row in sorted(rows, key=lambda r: r[0]):
        fmt = messages[name][0]
        out += HEAD + bytes([types[name]]) + struct.pack("<" + "".join(_STRUCT[c] for c in fmt), *row)
    path.write_bytes(bytes(out))
    return path


IMU = ("QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
ATT = ("Qffffff", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw")
XKF1 = ("QBffffff", "TimeUS,C,Roll,Pitch,Yaw,PN,PE,PD")
MAG = ("QBfff", "TimeUS,I,MagX,MagY,MagZ")
PARM = ("QNf", "TimeUS,Name,Value")
